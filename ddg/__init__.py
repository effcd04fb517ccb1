"""ddg: generative–evaluative dexterous grasping of novel objects from a single view."""

from ddg.errors import (
    ConfigError,
    DatasetError,
    DdgError,
    HandError,
    MeshError,
    SceneError,
    SensingError,
    SimError,
)

__version__ = "0.1.0"

__all__ = [
    "ConfigError",
    "DatasetError",
    "DdgError",
    "HandError",
    "MeshError",
    "SceneError",
    "SensingError",
    "SimError",
    "__version__",
]
