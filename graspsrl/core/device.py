"""The device rule every stage uses: ``auto`` picks CUDA when present, else the CPU."""

from __future__ import annotations

import torch

from graspsrl.errors import ConfigError


def resolve_device(name: str) -> torch.device:
    """``"auto"`` → ``cuda`` if available else ``cpu``; ``cuda*`` without CUDA is a ConfigError."""
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name.startswith("cuda") and not torch.cuda.is_available():
        raise ConfigError(f"device {name!r} requested but CUDA is not available")
    return torch.device(name)
