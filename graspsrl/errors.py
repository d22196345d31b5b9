"""Errors users can act on. The CLI prints them as one line and exits non-zero."""

from __future__ import annotations


class GraspSRLError(Exception):
    """Base class: a problem with the user's input, named in one line."""

    exit_code = 2


class ConfigError(GraspSRLError):
    """An invalid configuration value, preset or config file."""


class DatasetError(GraspSRLError):
    """A missing, foreign, incomplete or corrupt dataset."""


class ArtifactError(GraspSRLError):
    """A missing or unreadable run directory or checkpoint."""


def one_line(exc: BaseException) -> str:
    """``TypeName: first line of the message``: a foreign exception (a hub client's, a
    library's) as the tail of a one-line error."""
    first = (str(exc).splitlines() or [""])[0]
    return f"{type(exc).__name__}: {first}"
class LockError(GraspSRLError):
    """Another process holds the writer lock of an artifact (or took it over from us)."""
