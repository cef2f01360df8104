# One panoramic object detection from the base (docs/recording-format.md).
# Bearing in the base frame (rad, counter-clockwise from base x, wrapped to (-pi, pi]).
float32 bearing_rad
# Range (m); meaningful only when has_range is true.
bool has_range
float32 range_m
string label
# The detection's feature, L2-normalised; length = the recording's feature_dim.
float32[] feature
# Detection confidence in [0, 1].
float32 confidence
