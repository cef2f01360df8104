# The scene objects whose surfaces produced a segment's points: one for a clean mask, several
# for an under-segmented one, none for a false segment.
uint32[] object_ids
