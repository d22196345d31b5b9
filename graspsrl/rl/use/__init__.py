"""Using a trained run: evaluation, the policy object, plots, diagnostics, wrappers.

Nothing here imports :mod:`graspsrl.rl.loop` (``tests/test_layers.py`` checks it).
"""
