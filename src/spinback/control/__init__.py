"""spinback.control."""
