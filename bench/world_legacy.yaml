# The world's simulation settings before it was made faster (graspsrl.collect.config.LEGACY):
# pybullet's default 50 constraint-solver iterations per substep and TinyRenderer.
# Same substep (1/240 s), motion, contacts and task. Use with any preset, e.g.
#   graspsrl rollout --preset paper --config bench/world_legacy.yaml
solver_iterations: 50
renderer: tiny
