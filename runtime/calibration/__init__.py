"""Odometry calibration with a tape measure (``sbtwr calibrate``; README.md)."""
