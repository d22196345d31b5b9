"""Package versions recorded in every artifact."""

from __future__ import annotations

import platform
from importlib import metadata

_PACKAGES = ("graspsrl", "numpy", "pybullet", "zarr", "torch", "gymnasium", "safetensors")


def package_versions(extra: tuple[str, ...] = ()) -> dict[str, str]:
    """``{"python": ..., "numpy": ..., ...}`` for the packages that shape an artifact."""
    out = {"python": platform.python_version()}
    for name in _PACKAGES + extra:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "absent"
    return out
