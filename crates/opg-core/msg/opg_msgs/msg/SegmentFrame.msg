# All segments of one camera frame (docs/recording-format.md). Topic /opg/segments.
# header.stamp = frame time since the start of the recording; header.frame_id = "camera_optical".
std_msgs/Header header
# The frame index (0, 1, 2, ...); equals the MCAP message sequence number.
uint32 frame_index
# Camera pose from odometry (world_from_camera = odom * base_from_camera), metres.
geometry_msgs/Pose world_from_camera
CameraIntrinsics intrinsics
Segment[] segments
