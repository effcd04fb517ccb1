"""Viewer presets from ``layouts/<name>.toml`` (format: layouts/README.md)."""

from __future__ import annotations

import dataclasses
import tomllib
from pathlib import Path

from ddg.errors import ConfigError
from ddg_viz._defaults import LAYOUTS

PANELS = ("browse", "scene", "gm", "compare", "replay", "tune", "record")
ALIASES = {"rank": "compare"}
"""Panel names of earlier layouts: ``rank`` is now the Compare workspace."""
LAYERS = ("object_mesh", "cloud", "frustums", "candidates", "densities", "replay", "contacts")
CLOUD_COLOURS = ("depth", "curvature", "normal")
CANDIDATE_COLOURS = ("likelihood", "em", "outcome")


@dataclasses.dataclass
class Layout:
    """Which panels are open, which layers shown, how they are coloured, where the camera is."""

    name: str = "default"
    description: str = ""
    open: tuple[str, ...] = ("scene", "gm", "browse")
    layers: dict[str, bool] = dataclasses.field(
        default_factory=lambda: {n: n != "object_mesh" and n != "densities" for n in LAYERS}
    )
    cloud_colour: str = "depth"
    candidate_colour: str = "em"
    """"em" colours by the ranker's score (the GM likelihood while ranking by it)."""
    top_k: int = 10
    scorer: str | None = None
    tune_method: str = "GA1"
    camera_position: tuple[float, float, float] = (0.55, -0.55, 0.45)
    camera_look_at: tuple[float, float, float] = (0.0, 0.0, 0.08)

    def __post_init__(self) -> None:
        _check(self.open, PANELS, "panel")
        _check(self.layers, LAYERS, "layer")
        _check([self.cloud_colour], CLOUD_COLOURS, "cloud colouring")
        _check([self.candidate_colour], CANDIDATE_COLOURS, "candidate colouring")
        if not 1 <= int(self.top_k) <= 100:
            raise ConfigError(f"top_k must be 1..100; got {self.top_k}")


def _check(names, valid, what: str) -> None:
    bad = [n for n in names if n not in valid]
    if bad:
        raise ConfigError(f"unknown {what} {', '.join(map(repr, bad))}; known: {', '.join(valid)}")


def available(folder: Path = LAYOUTS) -> list[str]:
    """The viewer layouts in ``folder``: every ``*.toml`` except rerun blueprints
    (``rerun_*.toml``, the layouts of ``ddg record``, which the viewer cannot apply)."""
    return sorted(p.stem for p in Path(folder).glob("*.toml") if not p.stem.startswith("rerun_"))


def load_layout(name_or_path: str | None, folder: Path = LAYOUTS) -> Layout:
    """A layout by name (``layouts/<name>.toml``) or path; None → the built-in default."""
    if name_or_path is None:
        return Layout()
    path = Path(name_or_path)
    if path.suffix != ".toml":
        path = Path(folder) / f"{name_or_path}.toml"
    if not path.is_file():
        raise ConfigError(
            f"no layout {name_or_path!r} ({path}); known: {', '.join(available(folder)) or 'none'}"
        )
    try:
        d = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"layout {path} is not valid TOML: {exc}") from exc
    known = {"name", "description", "panels", "layers", "colouring", "camera", "rank", "tune"}
    _check(d, sorted(known), f"section in {path.name}:")
    base = Layout()
    layers = dict(base.layers)
    layers.update(d.get("layers", {}))
    col = d.get("colouring", {})
    cam = d.get("camera", {})
    return Layout(
        name=d.get("name", path.stem),
        description=d.get("description", ""),
        open=tuple(ALIASES.get(n, n) for n in d.get("panels", {}).get("open", base.open)),
        layers=layers,
        cloud_colour=col.get("cloud", base.cloud_colour),
        candidate_colour=col.get("candidates", base.candidate_colour),
        top_k=int(d.get("rank", {}).get("top_k", base.top_k)),
        scorer=d.get("rank", {}).get("scorer"),
        tune_method=d.get("tune", {}).get("method", base.tune_method),
        camera_position=tuple(cam.get("position", base.camera_position)),
        camera_look_at=tuple(cam.get("look_at", base.camera_look_at)),
    )
