# geometry_msgs/msg/PoseStamped (ROS 2 common_interfaces).
std_msgs/Header header
Pose pose
