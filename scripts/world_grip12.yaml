# The "firm-grip" world of docs/results.md, round 5: a 12 N gripper with pads at friction 0.7
# (the default world: 8 N, 0.4). Give it to `graspsrl collect --config` and `graspsrl rl train --world`.
world:
  gripper_force: 12.0
  finger_friction: 0.7
