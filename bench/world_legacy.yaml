# The legacy world (graspsrl.collect.config.WORLD_VERSIONS["legacy"]): the v1 world with the
# simulation settings before it was made faster: pybullet's default 50 constraint-solver
# iterations per substep and TinyRenderer. Same substep (1/240 s), motion, contacts and task
# as v1. Use with any preset, e.g.
#   graspsrl rollout --preset paper --config bench/world_legacy.yaml
world_version: legacy
