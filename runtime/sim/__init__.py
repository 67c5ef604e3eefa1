"""The closed loop: plant, controller, sensors, estimator and motors stepped together."""
