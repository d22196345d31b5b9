"""Record the episodes an env plays as :class:`EpisodeData`, ready for a :class:`ShardWriter`.

Used by the collector (scripted data) and by ``graspsrl rl eval`` (the evaluation episodes
of a trained actor, stored as a dataset at ``RUN/episodes`` so ``export lerobot`` reads it).
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np

from graspsrl.datasets.writer import EpisodeData


class EpisodeRecorder(gymnasium.Wrapper):
    """Keeps every observation, action, reward and info since the last ``reset``."""

    def __init__(self, env: gymnasium.Env) -> None:
        super().__init__(env)
        self._obs: list[dict[str, np.ndarray]] = []
        self._infos: list[dict[str, Any]] = []
        self._actions: list[np.ndarray] = []
        self._rewards: list[float] = []
        self._dones: list[bool] = []
        self._terminated: list[bool] = []
        self._seed = 0

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> Any:
        obs, info = self.env.reset(seed=seed, options=options)
        self._obs, self._infos = [obs], [info]
        self._actions, self._rewards, self._dones = [], [], []
        self._terminated = []
        self._seed = 0 if seed is None else int(seed)
        return obs, info

    def step(self, action: Any) -> Any:
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._actions.append(np.asarray(action, np.float32))
        self._rewards.append(float(reward))
        self._dones.append(bool(terminated or truncated))
        # the dataset's terminated: the env's (a stop or a collision) or a success, which
        # ends the task even on the step where time runs out (see graspsrl.datasets.schema)
        self._terminated.append(bool(terminated or info.get("success", False)))
        self._obs.append(obs)
        self._infos.append(info)
        return obs, reward, terminated, truncated, info

    def episode(self) -> EpisodeData:
        """The episode played since the last reset (it must have ended)."""
        if not self._dones or not self._dones[-1]:
            raise RuntimeError("episode() called before the episode ended")
        first, last = self._infos[0], self._infos[-1]
        return EpisodeData(
            rgb=np.stack([o["rgb"] for o in self._obs]),
            mask=np.stack([o["mask"] for o in self._obs]),
            state=np.stack([o["state"] for o in self._obs]).astype(np.float32),
            action=np.stack(self._actions),
            reward=np.asarray(self._rewards, np.float32),
            done=np.asarray(self._dones, bool),
            terminated=np.asarray(self._terminated, bool),
            target=int(first["target_id"]),
            gripper_pose=np.stack([i["gripper_pose"] for i in self._infos]).astype(np.float32),
            target_pose=np.stack([i["target_pose"] for i in self._infos]).astype(np.float32),
            grasped=np.asarray([bool(i["grasped"]) for i in self._infos]),
            success=bool(last["success"]),
            objects=tuple(int(o) for o in first.get("object_indices", ())),
            seed=self._seed,
            held_id=np.asarray([int(i.get("held_id", -1)) for i in self._infos], np.int32),
        )
