"""A robot's numbers: parameter sets, motors, the bundled robots."""
