"""The ``graspsrl`` command line: one thin command per stage."""
