"""The Hand: joints, links, limits, closing motion and waypoint checks of one hand spec."""

from __future__ import annotations

from functools import cached_property
from pathlib import Path

import mujoco
import numpy as np

from ddg.errors import HandError, known
from ddg.hands._mjcf import MODEL_PREFIX, HandHandles, attach, build_hand_into, load_hand_subtree
from ddg.hands._spec import HandSpec, builtin_hands, read_spec

__all__ = ["JOINT_TOLERANCE", "MODEL_PREFIX", "QUAT_TOLERANCE", "Hand", "load_hand"]

#: Joints this far (rad) outside their limits are clipped; farther is an error.
JOINT_TOLERANCE = 0.05
#: Quaternions whose norm is within this of 1 are normalised; farther is an error.
QUAT_TOLERANCE = 0.05


class Hand:
    """A hand described by a :class:`HandSpec`, with its compiled MuJoCo model.

    The waypoint vector is ``[px, py, pz, qw, qx, qy, qz, j_0 .. j_{D-1}]`` (m, wxyz, rad): the
    pose of the root ("wrist") body frame in the world or camera frame, then the joints in
    ``joint_names`` order. ``palm_normal``, ``finger_direction`` and ``thumb_direction`` give that
    frame's axes (for dlr2: +x palm normal, +z towards the middle fingertip, +y towards the thumb).

    ``model`` is the hand alone, as ``attach`` adds it (names prefixed MODEL_PREFIX, free joint
    on the root at qpos[0:7], then the joints), without the mocap body.
    """

    def __init__(self, spec: HandSpec) -> None:
        self.spec = spec
        child, _ = load_hand_subtree(spec)
        rng = np.array([child.joint(j).range for j in spec.joints], dtype=float)
        flat = [j for j, (lo, hi) in zip(spec.joints, rng, strict=True) if not lo < hi]
        if flat:
            raise HandError(
                f"{spec.source}: joint(s) {', '.join(flat)} have no range in {spec.mjcf.name}; "
                "give one in [limits]"
            )
        self._lower, self._upper = rng[:, 0].copy(), rng[:, 1].copy()
        self._index = {j: i for i, j in enumerate(spec.joints)}
        scene = mujoco.MjSpec()
        scene.modelname = spec.name
        build_hand_into(scene, self, MODEL_PREFIX)
        self.model: mujoco.MjModel = scene.compile()
        self._open = np.clip(np.zeros(self.n_joints), self._lower, self._upper)
        for j, v in spec.open.items():
            self._open[self._index[j]] = v
        self._open = self.apply_coupling(np.clip(self._open, self._lower, self._upper))
        self._close = np.zeros(self.n_joints)
        for j, v in spec.close.items():
            self._close[self._index[j]] = v
        frame = {"palm_normal": (1, 0, 0), "fingers": (0, 0, 1), "thumb_side": (0, 1, 0)}
        frame |= spec.frame
        self.palm_normal, self.finger_direction, self.thumb_direction = (
            np.asarray(frame[k], dtype=float) / np.linalg.norm(frame[k])
            for k in ("palm_normal", "fingers", "thumb_side")
        )

    def __repr__(self) -> str:
        return f"Hand({self.name!r}, D={self.n_joints}, links={len(self.links)})"

    @property
    def name(self) -> str:
        return self.spec.name

    @property
    def joint_names(self) -> tuple[str, ...]:
        """The D joint names in waypoint order."""
        return self.spec.joints

    @property
    def n_joints(self) -> int:
        return len(self.spec.joints)

    @property
    def waypoint_dim(self) -> int:
        """7 + D: position (3), wxyz quaternion (4), joints (D)."""
        return 7 + self.n_joints

    @property
    def lower(self) -> np.ndarray:
        """(D,) float64 lower joint limits, rad."""
        return self._lower.copy()

    @property
    def upper(self) -> np.ndarray:
        """(D,) float64 upper joint limits, rad."""
        return self._upper.copy()

    @property
    def open_config(self) -> np.ndarray:
        """(D,) float64 open pre-shape, rad."""
        return self._open.copy()

    @property
    def close_amount(self) -> np.ndarray:
        """(D,) float64 per-joint closing motion, rad (0 for joints that keep their angle)."""
        return self._close.copy()

    @property
    def root(self) -> str:
        """Name of the root (wrist) body whose frame the waypoint pose places."""
        return self.spec.root

    @property
    def finger_links(self) -> dict[str, tuple[str, ...]]:
        """Finger name -> link body names, proximal to distal."""
        return dict(self.spec.fingers)

    @cached_property
    def links(self) -> tuple[str, ...]:
        """All contact links: the palm, then each finger's links proximal to distal."""
        return (self.spec.palm, *(b for v in self.spec.fingers.values() for b in v))

    @cached_property
    def link_finger(self) -> tuple[str, ...]:
        """For each of ``links``: its finger name ("palm" for the palm)."""
        return ("palm", *(f for f, v in self.spec.fingers.items() for _ in v))

    @cached_property
    def body_names(self) -> tuple[str, ...]:
        """All bodies of the hand (``model`` order, root first), as returned by fk(all_bodies)."""
        n = len(MODEL_PREFIX)
        return tuple(self.model.body(b).name[n:] for b in range(1, self.model.nbody))

    def joint_index(self, name: str) -> int:
        """Index of joint ``name`` in the joint vector."""
        try:
            return self._index[name]
        except KeyError:
            raise HandError(
                f"hand {self.name!r} has no joint {name!r}; known: {known(self._index)}"
            ) from None

    def _joints(self, q: np.ndarray, what: str = "q") -> np.ndarray:
        q = np.asarray(q, dtype=float)
        if q.ndim == 0 or q.shape[-1] != self.n_joints:
            raise HandError(
                f"{what} has shape {q.shape}; expected (..., {self.n_joints}) joint angles "
                f"for hand {self.name!r}"
            )
        return q

    def apply_coupling(self, q: np.ndarray) -> np.ndarray:
        """(..., D) joints with every coupled joint set to ``ratio * leader + offset``, clipped."""
        q = self._joints(q).copy()
        for c in self.spec.coupling:
            i, j = self._index[c.joint], self._index[c.follows]
            q[..., i] = np.clip(c.ratio * q[..., j] + c.offset, self._lower[i], self._upper[i])
        return q

    def close_target(self, q: np.ndarray) -> np.ndarray:
        """(..., D) joint targets for the closing phase from the grasp joints q (..., D) rad:
        ``clip(q + close_amount, lower, upper)``."""
        return np.clip(self._joints(q) + self._close, self._lower, self._upper)

    def ctrl(self, q_target: np.ndarray) -> np.ndarray:
        """(..., A) position-actuator controls for joint targets (..., D) rad (ctrl = target)."""
        idx = [self._index[j] for j in self.spec.actuators.joints]
        return np.clip(self._joints(q_target), self._lower, self._upper)[..., idx]

    def validate_waypoints(self, w: np.ndarray) -> np.ndarray:
        """Check waypoints (7+D,), (N, 7+D) or (N, T, 7+D); return a float64 copy.

        Quaternions within QUAT_TOLERANCE of unit norm are normalised, joints within
        JOINT_TOLERANCE rad of their limits are clipped. Raises HandError for a wrong length,
        NaN/inf, quaternions far from unit, or joints far outside their limits.
        """
        w = np.array(w, dtype=float)
        n = self.waypoint_dim
        if w.ndim not in (1, 2, 3) or w.shape[-1] != n:
            raise HandError(
                f"waypoints have shape {w.shape}; hand {self.name!r} expects (..., {n}) = "
                f"position (3) + wxyz quaternion (4) + {self.n_joints} joints, with 1-3 dims"
            )
        bad = ~np.isfinite(w)
        if bad.any():
            idx = np.argwhere(bad)[0]
            raise HandError(
                f"waypoints contain {int(bad.sum())} non-finite value(s); first at index "
                f"{tuple(int(i) for i in idx)} = {w[tuple(idx)]}"
            )
        norm = np.linalg.norm(w[..., 3:7], axis=-1)
        far = np.abs(norm - 1.0) > QUAT_TOLERANCE
        if far.any():
            idx = tuple(int(i) for i in np.argwhere(far)[0]) if w.ndim > 1 else ()
            raise HandError(
                f"waypoint {idx or ''} has quaternion {w[idx][3:7]} with norm {norm[idx]:.4f}; "
                f"expected a unit wxyz quaternion (within {QUAT_TOLERANCE})"
            )
        w[..., 3:7] /= norm[..., None]
        q = w[..., 7:]
        excess = np.maximum(self._lower - q, q - self._upper)
        far = excess > JOINT_TOLERANCE
        if far.any():
            idx = tuple(int(i) for i in np.argwhere(far)[0])
            j = idx[-1]
            raise HandError(
                f"waypoint {idx[:-1] or ''} joint {self.joint_names[j]!r} (vector index {7 + j}) "
                f"= {q[idx]:.4f} rad is outside [{self._lower[j]:.4f}, {self._upper[j]:.4f}] by "
                f"more than {JOINT_TOLERANCE} rad ({int(far.sum())} such value(s) in all)"
            )
        w[..., 7:] = np.clip(q, self._lower, self._upper)
        return w

    def waypoint(self, pos=(0.0, 0.0, 0.0), quat_wxyz=(1.0, 0.0, 0.0, 0.0), q=None) -> np.ndarray:
        """One waypoint (7+D,) from a position (m), a wxyz quaternion and joints (default: open)."""
        q = self.open_config if q is None else self._joints(q)
        return np.concatenate([np.asarray(pos, float), np.asarray(quat_wxyz, float), q])

    def attach(self, spec: mujoco.MjSpec, prefix: str = "hand/") -> HandHandles:
        """Add this hand to a scene spec; see :func:`ddg.hands.attach`."""
        return attach(self, spec, prefix)


_CACHE: dict[Path, Hand] = {}


def load_hand(name_or_path: str | Path = "dlr2") -> Hand:
    """A hand by built-in name ("dlr2", "shadow") or by the path of a spec.toml (cached).

    Once loaded from a path, the hand is also known by its name in this process, so what
    records only the name (a demonstration, a grasp model) finds it again."""
    builtin = builtin_hands()
    key = str(name_or_path)
    by_name = {h.name: h for h in _CACHE.values()}
    if key in builtin:
        path = builtin[key]
    elif key in by_name and not Path(key).exists():
        return by_name[key]  # a hand loaded from its spec path is then known by its name
    else:
        path = Path(name_or_path)
        if path.is_dir():
            path = path / "spec.toml"
        if not path.is_file():
            raise HandError(
                f"unknown hand {key!r}: not a built-in hand and no spec.toml at that path; "
                f"known: {known(builtin)}"
            )
    path = path.resolve()
    if path not in _CACHE:
        _CACHE[path] = Hand(read_spec(path))
    return _CACHE[path]
