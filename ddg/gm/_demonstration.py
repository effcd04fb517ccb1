"""A demonstrated grasp: what a grasp model is learned from (paper, "Model learning").

A demonstration holds the object's point cloud from several views (the object model's input),
the demonstrated approach trajectory ending at the final grasp, and the closing path of the hand
configuration, from the pre-grasp ``h^t_c`` (start) to the grasp ``h^g_c`` (end), eq. 5–6.

File format (``.npz``, no pickle): ``waypoints`` (W, 7+D) float64 world-frame trajectory (the last
row is the grasp: wrist pose + ``h^g_c``), ``pregrasp_config`` (D,), ``cloud`` (N, 3) float32 world
points, ``viewpoints`` (V, 3) camera positions the cloud was seen from, ``view_index`` (N,) int16
(which viewpoint saw each point), and ``meta`` (a JSON string: name, grasp_type, grasp_type_name,
hand, object_id, scene dict, notes, format version).
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np

from ddg.errors import ConfigError, DdgError

__all__ = ["GRASP_TYPES", "DEMO_FORMAT_VERSION", "Demonstration"]

DEMO_FORMAT_VERSION = 1

GRASP_TYPES: tuple[str, ...] = (
    "pinch_support",
    "pinch",
    "pinch_bottom",
    "rim_side",
    "rim",
    "power_edge",
    "power",
    "power_tube",
    "handle",
    "tripod",
)
"""The ten grasp types, in one-hot order. The first six are the paper's names (real robot
section); the other four are ours, chosen to cover power and handle grasps."""


@dataclasses.dataclass(frozen=True, eq=False)
class Demonstration:
    """One demonstrated grasp. Units: metres, radians; quaternions wxyz; world frame."""

    name: str
    grasp_type: int
    """Index into :data:`GRASP_TYPES`."""
    hand: str
    """Hand name (e.g. ``"dlr2"``); a model is only valid for that hand."""
    object_id: str
    scene: dict
    """The :class:`ddg.scene.Scene` of the demonstration, as a dict."""
    waypoints: np.ndarray
    """(W, 7+D) approach trajectory; the last row is the grasp (wrist pose + grasp config)."""
    pregrasp_config: np.ndarray
    """(D,) hand configuration at the start of closing, ``h^t_c``."""
    cloud: np.ndarray
    """(N, 3) float32 object points from several views."""
    viewpoints: np.ndarray
    """(V, 3) camera positions of those views."""
    view_index: np.ndarray
    """(N,) int16 index into ``viewpoints`` of the view that saw each point."""
    notes: str = ""

    def __post_init__(self) -> None:
        w = np.asarray(self.waypoints)
        if w.ndim != 2 or w.shape[1] < 8 or len(w) < 1:
            raise ConfigError(
                f"demonstration {self.name!r}: waypoints must be (W, 7+D); got {w.shape}"
            )
        d = w.shape[1] - 7
        if np.asarray(self.pregrasp_config).shape != (d,):
            raise ConfigError(
                f"demonstration {self.name!r}: pregrasp_config must be ({d},); "
                f"got {np.asarray(self.pregrasp_config).shape}"
            )
        c = np.asarray(self.cloud)
        if c.ndim != 2 or c.shape[1] != 3 or len(c) == 0:
            raise ConfigError(
                f"demonstration {self.name!r}: cloud must be (N, 3), N > 0; got {c.shape}"
            )
        if np.asarray(self.view_index).shape != (len(c),):
            raise ConfigError(f"demonstration {self.name!r}: view_index must be ({len(c)},)")
        if not 0 <= self.grasp_type < len(GRASP_TYPES):
            raise ConfigError(
                f"demonstration {self.name!r}: grasp_type must be in [0, {len(GRASP_TYPES)}); "
                f"got {self.grasp_type}"
            )

    @property
    def grasp(self) -> np.ndarray:
        """(7+D,) the final grasp: wrist pose and ``h^g_c``."""
        return np.asarray(self.waypoints[-1])

    @property
    def grasp_config(self) -> np.ndarray:
        """(D,) the grasp configuration ``h^g_c``."""
        return np.asarray(self.waypoints[-1, 7:])

    @property
    def grasp_type_name(self) -> str:
        return GRASP_TYPES[self.grasp_type]

    def save(self, path: str | Path) -> Path:
        """Write the demonstration to ``path`` (.npz), atomically."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        meta = {
            "format_version": DEMO_FORMAT_VERSION,
            "name": self.name,
            "grasp_type": int(self.grasp_type),
            "grasp_type_name": self.grasp_type_name,
            "hand": self.hand,
            "object_id": self.object_id,
            "scene": self.scene,
            "notes": self.notes,
        }
        from ddg.gm._model import _save_npz

        _save_npz(
            path,
            {
                "waypoints": np.asarray(self.waypoints, dtype=np.float64),
                "pregrasp_config": np.asarray(self.pregrasp_config, dtype=np.float64),
                "cloud": np.asarray(self.cloud, dtype=np.float32),
                "viewpoints": np.asarray(self.viewpoints, dtype=np.float64),
                "view_index": np.asarray(self.view_index, dtype=np.int16),
                "meta": np.array(json.dumps(meta)),
            },
        )
        return path

    @classmethod
    def load(cls, path: str | Path) -> Demonstration:
        """Read a demonstration file; a bad or newer-format file is one clear error."""
        path = Path(path)
        if not path.is_file():
            raise DdgError(f"demonstration file not found: {path}")
        try:
            with np.load(path, allow_pickle=False) as z:
                arrays = {k: z[k] for k in z.files}
        except (OSError, ValueError) as e:
            raise DdgError(f"{path}: not a demonstration .npz file ({e})") from None
        need = {"waypoints", "pregrasp_config", "cloud", "viewpoints", "view_index", "meta"}
        if missing := need - set(arrays):
            raise DdgError(f"{path}: missing arrays {sorted(missing)}; expected {sorted(need)}")
        meta = json.loads(str(arrays["meta"]))
        if meta.get("format_version", 0) > DEMO_FORMAT_VERSION:
            raise DdgError(
                f"{path}: demonstration format {meta['format_version']} is newer than this ddg "
                f"reads ({DEMO_FORMAT_VERSION}); upgrade ddg"
            )
        return cls(
            name=meta["name"],
            grasp_type=int(meta["grasp_type"]),
            hand=meta["hand"],
            object_id=meta["object_id"],
            scene=meta["scene"],
            waypoints=arrays["waypoints"],
            pregrasp_config=arrays["pregrasp_config"],
            cloud=arrays["cloud"],
            viewpoints=arrays["viewpoints"],
            view_index=arrays["view_index"],
            notes=meta.get("notes", ""),
        )
