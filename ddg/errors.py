"""The exception root of ddg and its few subclasses.

Every error that ddg raises on bad input is a :class:`DdgError`. Messages name the offending
file or value and say what would have been valid, e.g.
``unknown class 'mugg'; known: ball, bottle, ...``.
"""

from __future__ import annotations

__all__ = [
    "ConfigError",
    "DatasetError",
    "DdgError",
    "HandError",
    "MeshError",
    "SceneError",
    "SensingError",
    "SimError",
    "known",
]


class DdgError(Exception):
    """Root of every error ddg raises on purpose."""


class ConfigError(DdgError, ValueError):
    """A configuration value is out of range or of the wrong kind."""


class MeshError(DdgError, ValueError):
    """A mesh file is missing, unreadable, not watertight, or in the wrong units."""


class SceneError(DdgError, ValueError):
    """A scene cannot be built from the values given."""


class SensingError(DdgError, ValueError):
    """A camera, depth image or point cloud is malformed or too sparse."""


class HandError(DdgError, ValueError):
    """A hand spec, joint vector or waypoint vector is malformed."""


class SimError(DdgError, RuntimeError):
    """A simulation could not be assembled or run."""


class DatasetError(DdgError, OSError):
    """A dataset store is missing, malformed, of another version, or read-only."""


def known(values) -> str:
    """Format a collection of valid values for an error message: ``'a, b, c'`` (sorted)."""
    return ", ".join(sorted(str(v) for v in values))
