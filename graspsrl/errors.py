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


class LockError(GraspSRLError):
    """Another process holds the writer lock of an artifact (or took it over from us)."""
