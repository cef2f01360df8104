//! Writing a recording of a world: trajectory → sensors → frames → MCAP.
