"""``python -m graspsrl`` = the ``graspsrl`` command."""

from graspsrl.cli.main import main

main()
