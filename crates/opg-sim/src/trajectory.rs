//! Exploration trajectories that visit every room, with odometry drift.
