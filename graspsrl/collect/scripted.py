"""The paper's weak exploration policy π_scripted (after Kalashnikov et al., QT-Opt).

At the first step of an episode it picks the (x, y) of the target's centre (from
``info["target_pose"]``, ground truth) and a random wrist yaw, then plays a fixed script:

- steps 1–3: the open gripper descends to table level (the workspace's lowest height) in
  three random descent steps (two intermediate heights drawn uniformly and sorted);
- step 4: the gripper closes where it is;
- steps 5–7: it returns to its starting height in three random ascent steps, the last of
  which also emits the termination command.

Every action gets zero-mean Gaussian noise, σ = 0.05 in the action's [-1, 1] units (the env
clips). Only ``info`` is read, never the pixels.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from graspsrl.collect.world import WORKSPACE, Workspace

NOISE_STD = 0.05
DESCENT_STEPS = 3
ASCENT_STEPS = 3
EPISODE_STEPS = DESCENT_STEPS + 1 + ASCENT_STEPS


class ScriptedPolicy:
    """π_scripted: ``act(obs, info) -> (6,) float32`` in [-1, 1] (noisy, then clipped).

    ``noise_std`` is the Gaussian noise σ in action units: :data:`NOISE_STD` = 0.05 as the
    paper collects, 0 for the noise-free script (``--policy scripted-clean``: the fair bar
    for a learned actor, which is evaluated without noise). The wrist yaw and the descent
    heights stay random either way: they are part of the script.
    """

    def __init__(
        self,
        seed: int | None = 0,
        workspace: Workspace = WORKSPACE,
        *,
        noise_std: float = NOISE_STD,
    ) -> None:
        self.rng = np.random.default_rng(seed)
        self.workspace = workspace
        self.noise_std = float(noise_std)
        self._plan: np.ndarray | None = None  # (EPISODE_STEPS, 6) noiseless actions

    def act(self, obs: dict[str, np.ndarray], info: dict[str, Any]) -> np.ndarray:
        step = int(info["step"])
        if step == 0 or self._plan is None:
            self._plan = self._make_plan(obs, info)
        base = self._plan[min(step, EPISODE_STEPS - 1)]
        noise = self.rng.normal(0.0, self.noise_std, size=6) if self.noise_std > 0 else 0.0
        # The env clips actions to its Box anyway; clipping here keeps recorded actions in it.
        return np.clip(base + noise, -1.0, 1.0).astype(np.float32)

    def _make_plan(self, obs: dict[str, np.ndarray], info: dict[str, Any]) -> np.ndarray:
        """The episode's noiseless actions: (x, y) over the target, random yaw and heights."""
        ws = self.workspace
        target = np.asarray(info["target_pose"], dtype=np.float64)
        grip = np.asarray(info["gripper_pose"], dtype=np.float64)
        yaw = float(self.rng.uniform(-ws.yaw_range, ws.yaw_range))
        xy_yaw = ws.to_action(np.array([target[0], target[1], grip[2]]), yaw)
        start_z = float(np.clip(xy_yaw[2], -1.0, 1.0))
        down = np.sort(self.rng.uniform(-1.0, start_z, size=DESCENT_STEPS - 1))[::-1]
        up = np.sort(self.rng.uniform(-1.0, start_z, size=ASCENT_STEPS - 1))
        heights = [*down, -1.0, -1.0, *up, start_z]
        plan = np.zeros((EPISODE_STEPS, 6))
        for i, z in enumerate(heights):
            closed = i >= DESCENT_STEPS
            plan[i] = (xy_yaw[0], xy_yaw[1], z, xy_yaw[3], -1.0 if closed else 1.0, -1.0)
        plan[-1, 5] = 1.0
        return np.clip(plan, -1.0, 1.0)
