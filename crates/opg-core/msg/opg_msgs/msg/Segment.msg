# One segment of a camera frame: a SAM-like mask lifted to 3D with depth (docs/recording-format.md).
# Points in the camera optical frame (x right, y down, z forward), metres, flattened x0 y0 z0 x1 y1 z1 ...
float32[] points_in_camera
# The segment's feature (CLIP-like), L2-normalised; length = the recording's feature_dim.
float32[] feature
# Detector label and crop caption; either may be empty.
string label
string caption
# Detection confidence in [0, 1].
float32 confidence
# Mask centroid [u, v] (px) and area (px).
float32[2] mask_centroid_px
uint32 mask_area_px
