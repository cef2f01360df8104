# geometry_msgs/msg/Point (ROS 2 common_interfaces).
float64 x
float64 y
float64 z
