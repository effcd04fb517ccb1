"""Hand specs: a TOML file next to an MJCF that says which joints, links and actuators make a hand.

A spec file (see ``assets/dlr2/spec.toml``)::

    name = "dlr2"              # hand name
    mjcf = "dlr2.xml"          # relative to the spec, absolute, or "package:<pkg>/<path>"
    extra = "shadow"           # optional: the ddg extra that installs a "package:" MJCF
    root = "palm"              # wrist body: the waypoint pose places this body's frame
    palm = "palm"              # palm link (a contact link)
    description = "..."        # optional
    joints = ["thumb_ABD", ...]          # waypoint order, all hinge joints under root
    [frame]                    # optional: unit axes of the root frame, in the root frame
    palm_normal = [1, 0, 0]; fingers = [0, 0, 1]; thumb_side = [0, 1, 0]
    [fingers]                  # finger name -> link bodies, proximal to distal
    thumb = ["thumb_proximal", ...]
    [actuators]                # one position actuator per listed joint (default: all)
    joints = [...]; kp = 1.0; forcerange = [-1.25, 1.25]
    [dynamics]                 # optional overrides for every hand joint
    damping = 0.1; armature = 0.002
    [limits]                   # optional per-joint [lower, upper] overrides (rad)
    [[coupling]]               # joint = ratio * follows + offset (rad)
    joint = "..._TIP"; follows = "..._OUT"; ratio = 1.0; offset = 0.0
    [open]                     # pre-shape (rad); unnamed joints: clip(0, lower, upper)
    [close]                    # closing motion (rad): target = clip(q + amount, lower, upper)
"""

from __future__ import annotations

import importlib.util
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from ddg.errors import HandError, known

__all__ = ["ActuatorSpec", "Coupling", "HandSpec", "builtin_hands", "read_spec"]

_ASSETS = Path(__file__).parent / "assets"

_TOP = {
    "name",
    "mjcf",
    "extra",
    "root",
    "palm",
    "description",
    "joints",
    "frame",
    "fingers",
    "actuators",
    "dynamics",
    "limits",
    "coupling",
    "open",
    "close",
}
_REQUIRED = ("name", "mjcf", "root", "palm", "joints", "fingers")
_FRAME = {"palm_normal", "fingers", "thumb_side"}
_ACTUATORS = {"joints", "kp", "forcerange"}
_DYNAMICS = {"damping", "armature", "frictionloss"}
_COUPLING = {"joint", "follows", "ratio", "offset"}


@dataclass(frozen=True)
class Coupling:
    """``q[joint] = ratio * q[follows] + offset`` (rad)."""

    joint: str
    follows: str
    ratio: float = 1.0
    offset: float = 0.0


@dataclass(frozen=True)
class ActuatorSpec:
    """Position actuators: ``ctrl = joint target`` (rad) for each joint in ``joints``."""

    joints: tuple[str, ...]
    kp: float = 1.0
    forcerange: tuple[float, float] = (-1.25, 1.25)


@dataclass(frozen=True)
class HandSpec:
    """A parsed, field-checked hand spec; MJCF-level checks happen when a :class:`Hand` is built."""

    name: str
    mjcf: Path
    root: str
    palm: str
    joints: tuple[str, ...]
    fingers: dict[str, tuple[str, ...]]
    actuators: ActuatorSpec
    source: Path
    description: str = ""
    extra: str | None = None
    frame: dict[str, tuple[float, float, float]] = field(default_factory=dict)
    dynamics: dict[str, float] = field(default_factory=dict)
    limits: dict[str, tuple[float, float]] = field(default_factory=dict)
    coupling: tuple[Coupling, ...] = ()
    open: dict[str, float] = field(default_factory=dict)
    close: dict[str, float] = field(default_factory=dict)


def builtin_hands() -> dict[str, Path]:
    """Built-in hand names -> their spec.toml paths."""
    return {p.parent.name: p for p in sorted(_ASSETS.glob("*/spec.toml"))}


def _check_keys(table: dict, valid: set[str], where: str, path: Path) -> None:
    unknown = sorted(set(table) - valid)
    if unknown:
        raise HandError(
            f"{path}: unknown field(s) {', '.join(map(repr, unknown))} in {where}; "
            f"valid fields: {known(valid)}"
        )


def _resolve_mjcf(value: str, spec_path: Path, extra: str | None) -> Path:
    if value.startswith("package:"):
        pkg, _, rel = value.removeprefix("package:").partition("/")
        found = importlib.util.find_spec(pkg)
        if found is None or not found.submodule_search_locations:
            hint = f"pip install ddg[{extra}]" if extra else f"pip install {pkg}"
            raise HandError(
                f"{spec_path}: the MJCF {value!r} needs the Python package {pkg!r}, which is "
                f"not installed; {hint}"
            )
        path = Path(next(iter(found.submodule_search_locations))) / rel
    else:
        path = Path(value)
        if not path.is_absolute():
            path = spec_path.parent / path
    if not path.is_file():
        raise HandError(f"{spec_path}: MJCF file {str(path)!r} (from mjcf = {value!r}) not found")
    return path


def _float_table(table: dict, where: str, path: Path) -> dict[str, float]:
    out = {}
    for k, v in table.items():
        if not isinstance(v, int | float) or isinstance(v, bool):
            raise HandError(f"{path}: [{where}] {k} = {v!r}; expected a number (rad)")
        out[k] = float(v)
    return out


def _vec3(v, where: str, path: Path) -> tuple[float, float, float]:
    if not (isinstance(v, list) and len(v) == 3 and all(isinstance(a, int | float) for a in v)):
        raise HandError(f"{path}: {where} = {v!r}; expected 3 numbers")
    return (float(v[0]), float(v[1]), float(v[2]))


def read_spec(path: str | Path) -> HandSpec:
    """Parse and field-check a hand spec.toml.

    Raises HandError for a missing file, TOML syntax errors, unknown or missing fields, and
    references to joints that are not in ``joints``.
    """
    path = Path(path)
    if not path.is_file():
        raise HandError(f"hand spec {str(path)!r} not found")
    try:
        raw = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise HandError(f"{path}: not valid TOML: {exc}") from exc
    _check_keys(raw, _TOP, "the top level", path)
    missing = [k for k in _REQUIRED if k not in raw]
    if missing:
        raise HandError(f"{path}: missing required field(s) {', '.join(missing)}")
    joints = raw["joints"]
    if not (isinstance(joints, list) and joints and all(isinstance(j, str) for j in joints)):
        raise HandError(f"{path}: joints must be a non-empty list of joint names")
    if len(set(joints)) != len(joints):
        dup = sorted({j for j in joints if joints.count(j) > 1})
        raise HandError(f"{path}: joints listed twice: {', '.join(dup)}")
    jset = set(joints)

    def need_joints(names, where: str) -> None:
        bad = [n for n in names if n not in jset]
        if bad:
            raise HandError(
                f"{path}: {where} names joint(s) {', '.join(map(repr, bad))} not in joints; "
                f"known: {known(jset)}"
            )

    fingers = raw["fingers"]
    if not isinstance(fingers, dict) or not fingers:
        raise HandError(f"{path}: [fingers] must map finger names to lists of link bodies")
    for k, v in fingers.items():
        if not (isinstance(v, list) and v and all(isinstance(b, str) for b in v)):
            raise HandError(f"{path}: [fingers] {k} = {v!r}; expected a list of body names")

    act = raw.get("actuators", {})
    _check_keys(act, _ACTUATORS, "[actuators]", path)
    act_joints = tuple(act.get("joints", joints))
    need_joints(act_joints, "[actuators]")
    fr = act.get("forcerange", [-1.25, 1.25])
    if not (isinstance(fr, list) and len(fr) == 2 and fr[0] < fr[1]):
        raise HandError(f"{path}: [actuators] forcerange = {fr!r}; expected [lower, upper] (N m)")
    actuators = ActuatorSpec(act_joints, float(act.get("kp", 1.0)), (float(fr[0]), float(fr[1])))

    frame = raw.get("frame", {})
    _check_keys(frame, _FRAME, "[frame]", path)
    dyn = raw.get("dynamics", {})
    _check_keys(dyn, _DYNAMICS, "[dynamics]", path)

    limits = {}
    for k, v in raw.get("limits", {}).items():
        if not (isinstance(v, list) and len(v) == 2 and v[0] < v[1]):
            raise HandError(f"{path}: [limits] {k} = {v!r}; expected [lower, upper] (rad)")
        limits[k] = (float(v[0]), float(v[1]))
    need_joints(limits, "[limits]")

    coupling = []
    for i, c in enumerate(raw.get("coupling", [])):
        _check_keys(c, _COUPLING, f"[[coupling]] #{i}", path)
        if "joint" not in c or "follows" not in c:
            raise HandError(f"{path}: [[coupling]] #{i} needs both joint and follows")
        need_joints([c["joint"], c["follows"]], f"[[coupling]] #{i}")
        coupling.append(
            Coupling(
                c["joint"], c["follows"], float(c.get("ratio", 1.0)), float(c.get("offset", 0))
            )
        )
    followers = [c.joint for c in coupling]
    if len(set(followers)) != len(followers) or set(followers) & {c.follows for c in coupling}:
        raise HandError(f"{path}: [[coupling]] must not chain or repeat followers")

    open_, close = (_float_table(raw.get(k, {}), k, path) for k in ("open", "close"))
    need_joints(open_, "[open]")
    need_joints(close, "[close]")
    extra = raw.get("extra")
    return HandSpec(
        name=str(raw["name"]),
        mjcf=_resolve_mjcf(str(raw["mjcf"]), path, extra),
        root=str(raw["root"]),
        palm=str(raw["palm"]),
        joints=tuple(joints),
        fingers={k: tuple(v) for k, v in fingers.items()},
        actuators=actuators,
        source=path,
        description=str(raw.get("description", "")),
        extra=extra,
        frame={k: _vec3(v, f"[frame] {k}", path) for k, v in frame.items()},
        dynamics=_float_table(dyn, "dynamics", path),
        limits=limits,
        coupling=tuple(coupling),
        open=open_,
        close=close,
    )
