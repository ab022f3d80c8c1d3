"""spinback.calibrate."""
