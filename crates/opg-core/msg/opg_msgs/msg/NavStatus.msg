# The opg node's navigation status (docs/ros.md). Topic opg/status: published on every change of
# state, goal or route, when something happened, and at status_rate_hz.
# header.stamp = the node's clock; header.frame_id = "map".
std_msgs/Header header
# idle, localising, servoing, reacquiring, approaching, arrived, gave_up, stopped
string state
# The goal as given: the phrase (goal_text), or "node N" (goal_node); empty without one.
string goal
# The goal node; meaningful only when has_goal_node is true.
bool has_goal_node
uint32 goal_node
# The graph object the phrase matched; meaningful only when has_matched_object is true.
bool has_matched_object
uint32 matched_object
string matched_label
# Why it matched (room, supporter, relation), or why nothing matched (with the nearest objects).
string match_explanation
# Why the robot is held still or gave up (stale detections, cancelled, no match, ...); empty
# while it drives.
string reason
# The node the robot last stood at ("node N"; empty when unknown).
string current_node
# The route: node ids, the goal last.
uint32[] route
# What happened since the previous status, oldest first, one JSON object each.
string[] events
# Messages received on the node's subscriptions, and those dropped as bad (malformed,
# non-finite, out of range, out-of-order stamps), since the node started.
uint64 messages_received
uint64 messages_dropped
# The last drop: "topic: why".
string last_drop
# Times the watchdog zeroed the command for stale detections or odometry.
uint64 stale_stops
