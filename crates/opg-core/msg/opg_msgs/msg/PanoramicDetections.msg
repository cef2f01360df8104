# The panoramic object detections of one frame (docs/recording-format.md). Topic /opg/detections.
# header.stamp = frame time since the start of the recording; header.frame_id = "base_link".
std_msgs/Header header
# The frame index (0, 1, 2, ...); equals the MCAP message sequence number.
uint32 frame_index
# The base pose from odometry (world_from_base), the same as /opg/pose/odom for this frame.
geometry_msgs/Pose world_from_base
# The detector's field of view (rad; 2*pi for a full panorama).
float32 fov_rad
Detection[] detections
