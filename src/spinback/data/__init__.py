"""spinback.data."""
