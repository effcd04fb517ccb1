"""Contact sheet of demonstrations: object cloud (or mesh) and the posed hand, matplotlib 3-D.

Like the paper's figure of the ten training grasps: the final hand pose, the sensed cloud in
black, and the cloud points within 1 cm of a finger link coloured by that link's finger.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ddg.hands import fk, hand_meshes

if TYPE_CHECKING:
    import trimesh

    from ddg.gm._demonstration import Demonstration
    from ddg.hands import Hand

__all__ = ["draw_grasp", "render_contact_sheet"]

_FINGER_COLOURS = {
    "palm": "tab:gray",
    "thumb": "tab:red",
    "fore": "tab:orange",
    "middle": "tab:green",
    "ring": "tab:blue",
    "little": "tab:purple",
}


def _near_link(hand: Hand, grasp: np.ndarray, cloud: np.ndarray, radius: float) -> np.ndarray:
    """(N,) index into ``hand.links`` of the nearest link within ``radius`` m, else -1."""
    from ddg.gm.demos._contact import link_points

    T = fk(hand, grasp)
    best = np.full(len(cloud), np.inf)
    owner = np.full(len(cloud), -1)
    for li, p in enumerate(link_points(hand)):
        if len(p) == 0:
            continue
        world = p @ T[li, :3, :3].T + T[li, :3, 3]
        d = np.linalg.norm(cloud[:, None] - world[None], axis=-1).min(1)
        closer = (d < best) & (d < radius)
        best[closer], owner[closer] = d[closer], li
    return owner


def draw_grasp(
    ax,
    hand: Hand,
    grasp: np.ndarray,
    cloud: np.ndarray | None = None,
    meshes: tuple[trimesh.Trimesh, ...] = (),
    elev: float = 25.0,
    azim: float = -60.0,
    title: str = "",
    max_points: int = 3000,
    focus: np.ndarray | None = None,
    half: float | None = None,
) -> None:
    """Draw one grasp (7+D,) on a 3-D axis: hand mesh (yellow), cloud, optional meshes.

    ``focus`` (3,) and ``half`` (m) set the view cube (default: everything drawn).
    """
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    hm = hand_meshes(hand, grasp)[0]
    ax.add_collection3d(
        Poly3DCollection(
            hm.vertices[hm.faces], facecolor=(0.95, 0.8, 0.2, 0.55), edgecolor="none", zorder=1
        )
    )
    pts = [hm.vertices]
    for m in meshes:
        ax.add_collection3d(
            Poly3DCollection(m.vertices[m.faces], facecolor=(0.4, 0.5, 0.7, 0.25), edgecolor="none")
        )
        pts.append(m.vertices)
    if cloud is not None and len(cloud):
        c = cloud[np.random.default_rng(0).permutation(len(cloud))[:max_points]]
        owner = _near_link(hand, grasp, c, 0.01)
        far = owner < 0
        ax.scatter(*c[far].T, s=0.6, c="k", depthshade=False)
        for li in np.unique(owner[~far]):
            sel = owner == li
            colour = _FINGER_COLOURS.get(hand.link_finger[li], "tab:cyan")
            ax.scatter(*c[sel].T, s=3.0, c=colour, depthshade=False)
        pts.append(c)
    allp = np.vstack(pts)
    centre = 0.5 * (allp.min(0) + allp.max(0)) if focus is None else np.asarray(focus, float)
    half = 0.5 * (allp.max(0) - allp.min(0)).max() if half is None else half
    for setter, c in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), centre, strict=True):
        setter(c - half, c + half)
    ax.set_box_aspect((1, 1, 1))
    ax.view_init(elev=elev, azim=azim)
    ax.set_axis_off()
    if title:
        ax.set_title(title, fontsize=8)


def _view_azimuth(demo: Demonstration) -> float:
    """Azimuth (deg) looking at the grasp from the side of the palm's back, slightly rotated."""
    from ddg.geometry import quat_to_matrix

    R = quat_to_matrix(demo.grasp[3:7])
    n = R[:, 0]
    return float(np.degrees(np.arctan2(-n[1], -n[0]))) + 70.0


def render_contact_sheet(demos: list[Demonstration], hand: Hand, path: str | Path) -> Path:
    """Write a 2 × 5 sheet of ``demos`` (each: cloud + final hand pose) to ``path`` (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(demos)
    cols = 5
    rows = (n + cols - 1) // cols
    fig = plt.figure(figsize=(3.2 * cols, 3.4 * rows), dpi=110)
    for i, demo in enumerate(demos):
        ax = fig.add_subplot(rows, cols, i + 1, projection="3d")
        title = f"{demo.grasp_type_name}\n{demo.object_id}"
        draw_grasp(ax, hand, demo.grasp, demo.cloud, azim=_view_azimuth(demo), title=title)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path
