"""spinback.learning."""
