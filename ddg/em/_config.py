"""EMConfig: architecture, preset widths, dropout, hand and the fitted input normalisation."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace

from ddg.errors import ConfigError, known

__all__ = [
    "ARCHS",
    "GRASP_DIM",
    "N_TYPES",
    "N_WAYPOINTS",
    "PRESETS",
    "EMConfig",
    "InputNorm",
]

#: The three evaluative architectures of the paper.
ARCHS = ("em1", "em2", "em3")
#: "paper": the published widths at 224×224; "lite": same structure, 1/8 widths, 112×112.
PRESETS = ("paper", "lite")
#: Waypoints per trajectory (the paper's 10).
N_WAYPOINTS = 10
#: Grasp types in the one-hot (the paper's 10 training grasps).
N_TYPES = 10
#: Length of the EM's grasp vector for the 27-number waypoint: 10 × 27 + 10.
GRASP_DIM = N_WAYPOINTS * 27 + N_TYPES

_PRESET_DEFAULTS = {
    "paper": {"image_size": 224, "width_div": 1},
    "lite": {"image_size": 112, "width_div": 8},
}
# Frozen image layers per arch: EM1 freezes VGG's 13 conv layers; EM2 (unstated) and EM3 train all.
_FROZEN_DEFAULT = {"em1": 13, "em2": 0, "em3": 0}


@dataclass(frozen=True)
class InputNorm:
    """Input normalisation fitted on a training set: ``(x - mean) / std`` per channel/feature."""

    image_mean: tuple[float, ...] = (0.0, 0.0, 0.0)
    """(3,) per-channel mean of the EM image (after resizing)."""
    image_std: tuple[float, ...] = (1.0, 1.0, 1.0)
    """(3,) per-channel standard deviation of the EM image, > 0."""
    grasp_mean: tuple[float, ...] | None = None
    """(G,) per-feature mean of the grasp vector; None = identity."""
    grasp_std: tuple[float, ...] | None = None
    """(G,) per-feature standard deviation of the grasp vector (> 0); None = identity."""

    def __post_init__(self) -> None:
        for name in ("image_mean", "image_std", "grasp_mean", "grasp_std"):
            v = getattr(self, name)
            if v is None:
                continue
            v = tuple(float(x) for x in v)
            if not all(math.isfinite(x) for x in v):
                raise ConfigError(f"InputNorm.{name} contains non-finite values")
            object.__setattr__(self, name, v)
        if len(self.image_mean) != 3 or len(self.image_std) != 3:
            raise ConfigError(
                f"InputNorm image mean/std must have 3 entries; got {len(self.image_mean)}, "
                f"{len(self.image_std)}"
            )
        if (self.grasp_mean is None) != (self.grasp_std is None):
            raise ConfigError("InputNorm.grasp_mean and grasp_std must both be given or both None")
        if self.grasp_mean is not None and len(self.grasp_mean) != len(self.grasp_std):
            raise ConfigError(
                f"InputNorm grasp mean has {len(self.grasp_mean)} entries, std "
                f"{len(self.grasp_std)}; expected equal lengths"
            )
        stds = self.image_std + (self.grasp_std or ())
        if min(stds) <= 0:
            raise ConfigError(f"InputNorm standard deviations must be > 0; got min {min(stds)}")


@dataclass(frozen=True)
class EMConfig:
    """An evaluative model: which architecture, how wide, for which hand, and its input scaling.

    Width fields left at 0 take the preset's value (paper widths divided by ``width_div``).
    """

    arch: str = "em3"
    """"em1" (VGG-16 + FC add), "em2" (ResNet-50 + tiled add) or "em3" (VGG + 1-D conv)."""
    preset: str = "paper"
    """"paper" (published widths, 224 px) or "lite" (1/8 widths, 112 px, trains on a CPU)."""
    image_size: int = 0
    """Side in pixels the 224×224 EM image is resized to before the backbone (0 = preset's)."""
    width_div: int = 0
    """Divisor applied to every conv and FC width of the paper (0 = preset's: 1 or 8)."""
    dropout: float = 0.5
    """Dropout probability after each hidden FC layer (the paper's 0.5)."""
    frozen_image_layers: int = -1
    """Leading image-backbone layers kept frozen (-1 = arch default: EM1 13 conv layers, else 0)."""
    upright: bool = False
    """Turn the EM image by 180° before the trunk. Stored EM images are in the DDG PNG's
    orientation, both axes flipped (``ddg.sensing.em_image_from_ddg``); a pre-trained trunk
    (ImageNet, or ``ddg pretrain-trunk`` on ``em_image`` of the camera's frame) learnt upright
    images, so ``train_em`` sets this when it loads backbone weights. False for a random trunk
    (a fixed turn changes nothing it could learn) and for checkpoints written before it."""
    hand: str = "dlr2"
    """Name of the hand whose waypoints the grasp vector holds."""
    joint_names: tuple[str, ...] = ()
    """The hand's joint names in waypoint order (empty = not recorded)."""
    waypoint_dim: int = 27
    """Numbers per waypoint: 7 (position + wxyz quaternion) + the hand's D joints."""
    n_waypoints: int = N_WAYPOINTS
    """Waypoints per trajectory (the paper's 10)."""
    n_types: int = N_TYPES
    """Grasp types in the one-hot (the paper's 10)."""
    norm: InputNorm = field(default_factory=InputNorm)
    """Per-channel image and per-feature grasp normalisation, fitted on the training set."""

    def __post_init__(self) -> None:
        if self.arch not in ARCHS:
            raise ConfigError(f"unknown EM arch {self.arch!r}; known: {known(ARCHS)}")
        if self.preset not in PRESETS:
            raise ConfigError(f"unknown EM preset {self.preset!r}; known: {known(PRESETS)}")
        d = _PRESET_DEFAULTS[self.preset]
        if self.image_size == 0:
            object.__setattr__(self, "image_size", d["image_size"])
        if self.width_div == 0:
            object.__setattr__(self, "width_div", d["width_div"])
        if self.frozen_image_layers < 0:
            object.__setattr__(self, "frozen_image_layers", _FROZEN_DEFAULT[self.arch])
        if not 32 <= self.image_size <= 224 or self.image_size % 16:
            raise ConfigError(f"image_size {self.image_size} must be a multiple of 16 in [32, 224]")
        if self.width_div not in (1, 2, 4, 8, 16):
            raise ConfigError(f"width_div {self.width_div} must be one of 1, 2, 4, 8, 16")
        if not 0.0 <= self.dropout < 1.0:
            raise ConfigError(f"dropout {self.dropout} must be in [0, 1)")
        if not 0 <= self.frozen_image_layers <= 13:
            raise ConfigError(
                f"frozen_image_layers {self.frozen_image_layers} must be in [0, 13] (VGG-16 has "
                "13 conv layers; for EM2 it counts stem + bottleneck convs up to 13)"
            )
        if self.waypoint_dim < 8 or self.n_waypoints < 2 or self.n_types < 1:
            raise ConfigError(
                f"waypoint_dim {self.waypoint_dim} (>= 8), n_waypoints {self.n_waypoints} (>= 2) "
                f"and n_types {self.n_types} (>= 1) are out of range"
            )
        if self.joint_names and len(self.joint_names) != self.waypoint_dim - 7:
            raise ConfigError(
                f"{len(self.joint_names)} joint names for waypoint_dim {self.waypoint_dim}; "
                f"expected {self.waypoint_dim - 7}"
            )
        object.__setattr__(self, "joint_names", tuple(self.joint_names))
        if isinstance(self.norm, dict):
            object.__setattr__(self, "norm", InputNorm(**self.norm))
        g = self.norm.grasp_mean
        if g is not None and len(g) != self.grasp_dim:
            raise ConfigError(
                f"InputNorm has {len(g)} grasp features; this config's grasp vector has "
                f"{self.grasp_dim} ({self.n_waypoints} × {self.waypoint_dim} + {self.n_types})"
            )

    @property
    def grasp_dim(self) -> int:
        """Length of the flat grasp vector: n_waypoints × waypoint_dim + n_types (280)."""
        return self.n_waypoints * self.waypoint_dim + self.n_types

    def width(self, paper_width: int) -> int:
        """A paper layer width scaled by ``width_div`` (at least 4)."""
        return max(4, paper_width // self.width_div)

    @classmethod
    def for_hand(cls, hand, **kwargs) -> EMConfig:
        """Config for a ``ddg.hands.Hand``: fills hand name, joint names and waypoint_dim."""
        return cls(
            hand=hand.name,
            joint_names=tuple(hand.joint_names),
            waypoint_dim=hand.waypoint_dim,
            **kwargs,
        )

    def with_norm(self, norm: InputNorm) -> EMConfig:
        """This config with another input normalisation."""
        return replace(self, norm=norm)

    def to_dict(self) -> dict:
        """JSON-ready dict (tuples become lists)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> EMConfig:
        """Inverse of :meth:`to_dict`; unknown keys are an error."""
        d = dict(d)
        fields = set(cls.__dataclass_fields__)
        extra = set(d) - fields
        if extra:
            raise ConfigError(f"EMConfig has no field(s) {known(extra)}; known: {known(fields)}")
        norm = d.pop("norm", None)
        if "joint_names" in d:
            d["joint_names"] = tuple(d["joint_names"])
        return cls(**d, norm=InputNorm(**norm) if norm is not None else InputNorm())
