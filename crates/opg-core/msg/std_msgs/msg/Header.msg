# std_msgs/msg/Header (ROS 2 common_interfaces).
builtin_interfaces/Time stamp
string frame_id
