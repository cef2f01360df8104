# geometry_msgs/msg/Pose (ROS 2 common_interfaces).
Point position
Quaternion orientation
