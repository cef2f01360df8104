//! Sensor models: panoramic detections, RGB-D-like segments, structure points.
