"""Built-in robot descriptions."""
