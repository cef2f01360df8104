# Simulator ground truth of one recorded frame (docs/recording-format.md, "Simulator ground
# truth"), on /opg/sim/truth with the frame's MCAP sequence number and stamp. Real recordings
# have no such channel; the mapper never reads it, only the evaluation does.
uint32 frame_index
# One entry per segment of the frame's /opg/segments message, in the same order.
SegmentTruth[] segments
# One entry per detection of the frame's /opg/detections message, in the same order: the
# detected scene object's id, -1 for a false detection.
int64[] detection_object_ids
