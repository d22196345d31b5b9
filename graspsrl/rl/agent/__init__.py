"""The parts of an RL agent, each usable and tested alone (see :mod:`graspsrl.rl`)."""
