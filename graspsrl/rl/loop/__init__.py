"""Training: the driver, the learner loop, the robots, the run directory, the prefill."""
