# builtin_interfaces/msg/Time (ROS 2 rcl_interfaces): time since an epoch.
int32 sec
uint32 nanosec
