"""What the robot measures and how it estimates its state: sensor specs, estimators."""
