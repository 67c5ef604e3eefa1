"""Grey-box identification from a robot's sensor log (README.md)."""
