"""spinback.env."""
