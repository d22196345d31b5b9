"""Import pybullet without its "pybullet build time" banner on the terminal.

The banner is printed by the C extension straight to the process's stderr at import, which
would interleave with every progress display and one-line error; file descriptors 1 and 2
are pointed at /dev/null for the duration of the import only.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import sys
from collections.abc import Iterator


@contextlib.contextmanager
def quiet_c_output() -> Iterator[None]:
    """Point file descriptors 1 and 2 at /dev/null for the block.

    C code (pybullet's import banner, the eglRenderer plugin's GL vendor banner and its
    goodbye on disconnect) prints straight to the process's stdout/stderr, which would
    interleave with progress displays and corrupt ``--json`` output.
    """
    sys.stdout.flush()
    sys.stderr.flush()
    saved = (os.dup(1), os.dup(2))
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        os.dup2(devnull, 2)
        yield
        ctypes.CDLL(None).fflush(None)  # flush C stdio while it still points at /dev/null
    finally:
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for fd in (*saved, devnull):
            os.close(fd)


def import_pybullet_quietly() -> None:
    if "pybullet" in sys.modules:
        return
    with quiet_c_output():
        import pybullet  # noqa: F401
