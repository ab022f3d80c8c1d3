"""spinback.cli."""
