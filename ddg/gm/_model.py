"""A learned GM1 grasp model (one per demonstration), its learning call and its .npz file.

File format (``.npz``, no pickle): ``meta`` (JSON string: format version, name, grasp_type,
hand, the contact links in order, the GM1Params), ``config/{grasp,pregrasp,lower,upper,scalars}``
and per contact model i ``contact/{i}/{u,curvatures,weights,points,distances}``. A GM1 file holds
several models, each under the prefix ``model{m}/``, and a top-level ``meta`` listing them.
"""

from __future__ import annotations

import dataclasses
import json
import os
import uuid
from pathlib import Path

import numpy as np

from ddg.errors import ConfigError, DdgError
from ddg.gm._config_model import ConfigModel
from ddg.gm._contact import ContactModel, learn_contact_models
from ddg.gm._demonstration import GRASP_TYPES, Demonstration
from ddg.gm._object_model import object_model
from ddg.gm._params import GM1Params
from ddg.hands import Hand, load_hand

__all__ = ["MODEL_FORMAT_VERSION", "GraspModel", "learn_grasp_model"]

MODEL_FORMAT_VERSION = 1
_CONTACT_FIELDS = ("u", "curvatures", "weights", "points", "distances")
_CONFIG_FIELDS = ("grasp", "pregrasp", "lower", "upper", "scalars")


@dataclasses.dataclass(frozen=True, eq=False)
class GraspModel:
    """Contact models and a configuration model learned from one demonstration (GM1)."""

    name: str
    grasp_type: int
    """Index into :data:`GRASP_TYPES`."""
    hand: str
    contacts: tuple[ContactModel, ...]
    """Contact models of the links near the object at the grasp, in ``Hand.links`` order."""
    config: ConfigModel
    params: GM1Params

    def __post_init__(self) -> None:
        if not self.contacts:
            raise ConfigError(f"grasp model {self.name!r} has no contact models")
        if not 0 <= self.grasp_type < len(GRASP_TYPES):
            raise ConfigError(
                f"grasp model {self.name!r}: grasp_type must be in [0, {len(GRASP_TYPES)}); "
                f"got {self.grasp_type}"
            )

    @property
    def links(self) -> tuple[str, ...]:
        return tuple(c.link for c in self.contacts)

    @property
    def masses(self) -> np.ndarray:
        """(C,) contact model masses Σ_j w_ij."""
        return np.array([c.mass for c in self.contacts])

    def to_arrays(self, prefix: str = "") -> dict[str, np.ndarray]:
        meta = {
            "format_version": MODEL_FORMAT_VERSION,
            "name": self.name,
            "grasp_type": int(self.grasp_type),
            "hand": self.hand,
            "links": list(self.links),
            "params": self.params.to_dict(),
        }
        out = {f"{prefix}meta": np.array(json.dumps(meta))}
        for k, v in self.config.to_arrays().items():
            out[f"{prefix}config/{k}"] = v
        for i, c in enumerate(self.contacts):
            for f in _CONTACT_FIELDS:
                out[f"{prefix}contact/{i}/{f}"] = np.asarray(getattr(c, f))
        return out

    @classmethod
    def from_arrays(cls, a: dict[str, np.ndarray], prefix: str = "", where: str = "") -> GraspModel:
        try:
            meta = json.loads(str(a[f"{prefix}meta"]))
            if meta.get("format_version", 0) > MODEL_FORMAT_VERSION:
                raise DdgError(
                    f"{where}: grasp model format {meta['format_version']} is newer than this ddg "
                    f"reads ({MODEL_FORMAT_VERSION}); upgrade ddg"
                )
            config = ConfigModel.from_arrays({k: a[f"{prefix}config/{k}"] for k in _CONFIG_FIELDS})
            contacts = tuple(
                ContactModel(link, *(a[f"{prefix}contact/{i}/{f}"] for f in _CONTACT_FIELDS))
                for i, link in enumerate(meta["links"])
            )
        except KeyError as e:
            raise DdgError(f"{where}: not a grasp model file (missing {e})") from None
        return cls(
            meta["name"], int(meta["grasp_type"]), meta["hand"], contacts, config,
            GM1Params.from_dict(meta["params"]),
        )  # fmt: skip

    def save(self, path: str | Path) -> Path:
        """Write the model to ``path`` (.npz, no pickle), atomically."""
        return _save_npz(path, self.to_arrays())

    @classmethod
    def load(cls, path: str | Path) -> GraspModel:
        """Read a model written by :meth:`save`; a bad file is one DdgError."""
        return cls.from_arrays(_load_npz(path), where=str(path))


def _save_npz(path: str | Path, arrays: dict[str, np.ndarray]) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    # A temp name of its own per writer: processes learning the same model at once must not
    # rename each other's half-written file.
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.{uuid.uuid4().hex[:8]}.tmp.npz")
    try:
        np.savez_compressed(tmp, **arrays)
        tmp.replace(path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def _load_npz(path: str | Path) -> dict[str, np.ndarray]:
    path = Path(path)
    if not path.is_file():
        raise DdgError(f"file not found: {path}")
    try:
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except (OSError, ValueError) as e:
        raise DdgError(f"{path}: not a .npz file ({e})") from None


def learn_grasp_model(
    demo: Demonstration, hand: Hand | None = None, params: GM1Params | None = None
) -> GraspModel:
    """Learn a GM1 grasp model from one demonstration (object model → contact models, config
    model); the object model is then discarded.

    Raises:
        ConfigError: the demonstration is for another hand, or no link has enough contacts.
    """
    params = params or GM1Params()
    hand = hand or load_hand(demo.hand)
    if hand.name != demo.hand:
        raise ConfigError(
            f"demonstration {demo.name!r} is for hand {demo.hand!r}, not {hand.name!r}"
        )
    om = object_model(demo.cloud, demo.viewpoints, demo.view_index, params)
    contacts = learn_contact_models(hand, demo.grasp, om, params)
    if not contacts:
        raise ConfigError(
            f"demonstration {demo.name!r}: no link has {params.min_contact_points} cloud "
            f"features within δ = {params.delta} m at the grasp; is the cloud in the world frame?"
        )
    config = ConfigModel.learn(
        demo.grasp_config, demo.pregrasp_config, hand.lower, hand.upper, params
    )
    return GraspModel(demo.name, int(demo.grasp_type), hand.name, contacts, config, params)
