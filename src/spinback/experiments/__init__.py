"""spinback.experiments."""
