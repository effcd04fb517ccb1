"""Rerun blueprints built from a small declarative layout file (``layouts/rerun_*.toml``).

A layout is a tree: ``root`` names a ``[group.NAME]`` (``kind`` horizontal | vertical | grid |
tabs, ``items``, optional ``shares``); each item names another group or a ``[view.NAME]``
(``type`` 3d | 2d | timeseries | textlog | barchart, ``title``, ``origin``, optional
``contents``, a list of rerun query expressions; optional ``hidden``, entity paths in the view
but drawn off at first, which the user can switch on in the blueprint panel; optional ``track``,
an entity a 3-D view's eye follows, such as a trial's object as it is lifted). Origins and
contents may use the placeholders ``{trial}``, ``{view}``, ``{cloud}`` and ``{ranker}``,
filled from :class:`LayoutContext`. ``timeline`` (default ``sim_time``) is the timeline the
viewer opens on; ``collapse_panels = true`` opens with the side and time panels folded (the
views fill the window); every 3-D view starts with the eye of the context (on the object) when
it has one.
"""

from __future__ import annotations

import dataclasses
import tomllib
from pathlib import Path

import rerun.blueprint as rrb

from ddg.errors import ConfigError, known

__all__ = [
    "DEFAULT_LAYOUT",
    "LayoutContext",
    "build_blueprint",
    "drop_empty_views",
    "grid_layout",
    "load_layout",
    "views_showing",
    "without_views",
]

#: The layout ``ddg record`` uses unless told otherwise.
DEFAULT_LAYOUT = Path(__file__).resolve().parents[2] / "layouts" / "rerun_scene.toml"

_GROUPS = {
    "horizontal": rrb.Horizontal,
    "vertical": rrb.Vertical,
    "grid": rrb.Grid,
    "tabs": rrb.Tabs,
}
_VIEWS = {
    "3d": rrb.Spatial3DView,
    "2d": rrb.Spatial2DView,
    "timeseries": rrb.TimeSeriesView,
    "textlog": rrb.TextLogView,
    "barchart": rrb.BarChartView,
}
_TOP_KEYS = {"name", "description", "root", "timeline", "collapse_panels", "group", "view"}
#: The timeline a recording opens on unless its layout names another.
DEFAULT_TIMELINE = "sim_time"
_GROUP_KEYS = {"kind", "items", "shares"}
_VIEW_KEYS = {"type", "title", "origin", "contents", "hidden", "track"}


@dataclasses.dataclass(frozen=True)
class LayoutContext:
    """Entity paths the placeholders of a layout stand for."""

    trial: str = "world/trials/rank_00"
    """``{trial}``: the trial the trial view replays."""
    view: str = "world/cameras/view_00"
    """``{view}``: the camera whose depth image the 2-D view shows."""
    cloud: str = "world/clouds/view_00"
    """``{cloud}``: the point cloud the 3-D views show."""
    eye: tuple[float, float, float] | None = None
    """Where the 3-D views' eye starts (world, m); None: rerun's own framing."""
    look: tuple[float, float, float] | None = None
    """The point the eye looks at (the object's centre)."""
    ranker: str = "gm"
    """``{ranker}``: the ranking's entity name under ``ranking/`` (``gm``, ``em``, ...)."""


def load_layout(path: str | Path | None = None) -> dict:
    """Read and check a layout file (default :data:`DEFAULT_LAYOUT`); errors name the file."""
    path = Path(path) if path is not None else DEFAULT_LAYOUT
    try:
        raw = tomllib.loads(path.read_text())
    except FileNotFoundError as exc:
        raise ConfigError(f"layout file {path} does not exist") from exc
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"layout file {path} is not valid TOML: {exc}") from exc
    _check_keys(raw, _TOP_KEYS, "the top level", path)
    groups, views = raw.get("group", {}), raw.get("view", {})
    for name, g in groups.items():
        _check_keys(g, _GROUP_KEYS, f"[group.{name}]", path)
        if g.get("kind") not in _GROUPS:
            raise ConfigError(
                f"{path}: [group.{name}] kind {g.get('kind')!r}; known: {known(_GROUPS)}"
            )
        if not g.get("items"):
            raise ConfigError(f"{path}: [group.{name}] needs a non-empty items list")
        if "shares" in g and len(g["shares"]) != len(g["items"]):
            raise ConfigError(f"{path}: [group.{name}] has {len(g['items'])} items but "
                              f"{len(g['shares'])} shares")  # fmt: skip
    for name, v in views.items():
        _check_keys(v, _VIEW_KEYS, f"[view.{name}]", path)
        if v.get("type") not in _VIEWS:
            raise ConfigError(
                f"{path}: [view.{name}] type {v.get('type')!r}; known: {known(_VIEWS)}"
            )
        if name in groups:
            raise ConfigError(f"{path}: {name!r} is both a group and a view")
    root = raw.get("root")
    if root not in groups:
        raise ConfigError(f"{path}: root {root!r} is not a group; groups: {known(groups)}")
    _check_tree(root, groups, views, path, ())
    timeline = raw.get("timeline", DEFAULT_TIMELINE)
    if not isinstance(timeline, str) or not timeline:
        raise ConfigError(f"{path}: timeline must be a timeline name; got {timeline!r}")
    collapse = raw.get("collapse_panels", False)
    if not isinstance(collapse, bool):
        raise ConfigError(f"{path}: collapse_panels must be true or false; got {collapse!r}")
    return {"name": raw.get("name", path.stem), "root": root, "timeline": timeline,
            "collapse_panels": collapse, "group": groups, "view": views}  # fmt: skip


def _check_keys(table: dict, valid: set[str], where: str, path: Path) -> None:
    if extra := set(table) - valid:
        raise ConfigError(f"{path}: unknown keys {known(extra)} in {where}; known: {known(valid)}")


def _check_tree(name: str, groups: dict, views: dict, path: Path, seen: tuple) -> None:
    if name in seen:
        raise ConfigError(f"{path}: group {name!r} contains itself ({' > '.join(seen)})")
    for item in groups[name]["items"]:
        if item in groups:
            _check_tree(item, groups, views, path, (*seen, name))
        elif item not in views:
            raise ConfigError(f"{path}: [group.{name}] item {item!r} is neither a group nor a "
                              f"view; known: {known([*groups, *views])}")  # fmt: skip


def _fill(text: str, ctx: LayoutContext) -> str:
    return text.format(**dataclasses.asdict(ctx))


def _build(name: str, layout: dict, ctx: LayoutContext):
    if name in layout["view"]:
        v = layout["view"][name]
        kwargs = {"origin": _fill(v.get("origin", "/"), ctx), "name": v.get("title", name)}
        if "contents" in v:
            kwargs["contents"] = [_fill(c, ctx) for c in v["contents"]]
        if "hidden" in v:  # in the view (its blueprint tree can show them) but drawn off
            hide = rrb.EntityBehavior(visible=False)
            kwargs["overrides"] = {_fill(h, ctx): hide for h in v["hidden"]}
        if v["type"] == "3d" and ctx.eye is not None and ctx.look is not None:
            track = _fill(v["track"], ctx) if "track" in v else None
            kwargs["eye_controls"] = rrb.archetypes.EyeControls3D(
                position=ctx.eye, look_target=ctx.look, eye_up=(0.0, 0.0, 1.0),
                tracking_entity=track,
            )  # fmt: skip
        return _VIEWS[v["type"]](**kwargs)
    g = layout["group"][name]
    children = [_build(item, layout, ctx) for item in g["items"]]
    kwargs = {}
    if "shares" in g and g["kind"] in ("horizontal", "vertical"):
        kwargs["column_shares" if g["kind"] == "horizontal" else "row_shares"] = g["shares"]
    return _GROUPS[g["kind"]](*children, **kwargs)


def views_showing(layout: dict, *prefixes: str) -> list[str]:
    """The views whose origin or included contents (placeholders unfilled) start with one of
    ``prefixes``, e.g. ``views_showing(layout, "tune", "world/tune")`` for the tuning views."""

    def shows(text: str) -> bool:
        t = text.removeprefix("+").strip().lstrip("/")
        return any(t.startswith(p) for p in prefixes)

    return [
        name
        for name, v in layout["view"].items()
        if shows(v.get("origin", "/"))
        or any(shows(c) for c in v.get("contents", ()) if not c.strip().startswith("-"))
    ]


def without_views(layout: dict, names) -> dict:
    """A copy of a loaded layout without the views ``names`` (e.g. the tuning views of a
    recording that holds no tuning run, which would open empty); a group left without items
    goes too, and shares follow their items."""
    import copy

    gone = set(names)
    out = copy.deepcopy(layout)
    for name in list(gone):
        out["view"].pop(name, None)
    changed = True
    while changed:
        changed = False
        for gname, g in list(out["group"].items()):
            keep = [k for k, item in enumerate(g["items"]) if item not in gone]
            if len(keep) == len(g["items"]):
                continue
            changed = True
            if "shares" in g:
                g["shares"] = [g["shares"][k] for k in keep]
            g["items"] = [g["items"][k] for k in keep]
            if not g["items"]:
                if gname == out["root"]:
                    raise ConfigError(f"layout {out['name']!r}: no view is left to show")
                del out["group"][gname]
                gone.add(gname)
    return out


def drop_empty_views(layout: dict, *, tuning: bool, trials: bool, gm_beside: bool = False,
                     why: bool = False) -> dict:  # fmt: skip
    """The layout without the views that would open empty or repeat another: the tuning views
    when the recording holds no tuning run, the trial views when it holds no trial, the
    saliency views (origin ``why``) without a saliency, and GM1's ranking view (origin
    ``ranking/gm``) unless an EM ranking is shown beside it."""
    gone = [] if tuning else views_showing(layout, "tune", "world/tune")
    if not why:
        gone += [n for n, v in layout["view"].items() if v.get("origin", "").startswith("why")]
    if not trials:
        gone += views_showing(layout, "{trial}", "world/trials")
    if not gm_beside:
        gone += [n for n, v in layout["view"].items() if v.get("origin") == "ranking/gm"]
    return without_views(layout, gone) if gone else layout


def grid_layout(layout: dict) -> dict:
    """A copy of a loaded layout with all its views in one grid and rerun's panels folded:
    every view on screen at once, as the browser test and the docs screenshots need (rerun
    draws its tabs on a canvas, where they cannot be clicked by name)."""
    import copy

    out = copy.deepcopy(layout)
    out["group"] = {"all": {"kind": "grid", "items": list(out["view"])}}
    out["root"], out["collapse_panels"] = "all", True
    return out


def build_blueprint(
    layout: dict | str | Path | None = None, context: LayoutContext | None = None
) -> rrb.Blueprint:
    """A rerun Blueprint from a layout (a dict from :func:`load_layout`, or a path to one)."""
    if not isinstance(layout, dict):
        layout = load_layout(layout)
    root = _build(layout["root"], layout, context or LayoutContext())
    timeline = rrb.TimePanel(timeline=layout.get("timeline", DEFAULT_TIMELINE))
    return rrb.Blueprint(root, timeline, collapse_panels=bool(layout.get("collapse_panels")))
