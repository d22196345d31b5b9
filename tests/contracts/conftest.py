"""Contract tests run on one CPU thread: they are small and must stay fast on 2 shared cores."""

from __future__ import annotations

import torch

torch.set_num_threads(1)
