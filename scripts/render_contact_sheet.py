"""Render a contact sheet of the 20 procedural object classes (headless, matplotlib).

Usage: ``python scripts/render_contact_sheet.py [out.png] [instances_per_class]``; writes
``docs/objects_contact_sheet.png`` by default: each class with several library instances, the
stand (for utensils and scissors) in grey, flat Lambert shading from one light.
"""

from __future__ import annotations

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import trimesh  # noqa: E402
from mpl_toolkits.mplot3d.art3d import Poly3DCollection  # noqa: E402

from ddg.objects import CLASSES, library_specs, make_object  # noqa: E402

_LIGHT = np.array([0.4, -0.6, 0.7]) / np.linalg.norm([0.4, -0.6, 0.7])


def _view_dir(elev: float, azim: float) -> np.ndarray:
    e, a = np.deg2rad(elev), np.deg2rad(azim)
    return np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])


def _draw(ax, mesh, rgb, elev: float = 22.0, azim: float = -60.0) -> None:
    # cull back faces and split big triangles: matplotlib sorts whole polygons by mean depth
    v, f = trimesh.remesh.subdivide_to_size(mesh.vertices, mesh.faces, 0.02, max_iter=8)
    m = trimesh.Trimesh(v, f, process=False)
    front = m.face_normals @ _view_dir(elev, azim) > 0.0
    tris = m.vertices[m.faces[front]]
    shade = 0.35 + 0.65 * np.clip(m.face_normals[front] @ _LIGHT, 0.0, 1.0)
    colors = np.clip(shade[:, None] * np.asarray(rgb)[None, :], 0, 1)
    ax.add_collection3d(
        Poly3DCollection(tris, facecolors=colors, edgecolors=colors, linewidths=0.3)
    )


def render(out: Path, per_class: int = 3) -> None:
    """Draw ``per_class`` library instances of every class into one PNG at ``out``."""
    specs = library_specs()
    cols = 4 * per_class
    rows = int(np.ceil(len(CLASSES) / 4))
    fig = plt.figure(figsize=(cols * 1.6, rows * 1.8), dpi=110)
    for ci, cls in enumerate(CLASSES):
        chosen = [s for s in specs if s.cls == cls][:per_class]
        for k in range(per_class):
            ax = fig.add_subplot(rows, cols, ci * per_class + k + 1, projection="3d")
            ax.set_axis_off()
            # a class with fewer objects than panels (dustpan) is shown from more sides
            azim = -60.0 if k < len(chosen) else -60.0 + 100.0 * k
            obj = make_object(chosen[min(k, len(chosen) - 1)])
            _draw(ax, obj.mesh, (0.85, 0.55, 0.3), azim=azim)
            allv = obj.mesh.vertices
            if obj.fixture is not None:
                _draw(ax, obj.fixture, (0.6, 0.6, 0.65), azim=azim)
                allv = np.vstack([allv, obj.fixture.vertices])
            lo, hi = allv.min(0), allv.max(0)
            c, r = 0.5 * (lo + hi), 0.5 * (hi - lo).max()
            ax.set_xlim(c[0] - r, c[0] + r)
            ax.set_ylim(c[1] - r, c[1] + r)
            ax.set_zlim(c[2] - r, c[2] + r)
            ax.set_box_aspect((1, 1, 1))
            ax.view_init(elev=22, azim=azim)
            ax.set_title(f"{obj.object_id}\n{obj.max_extent * 100:.0f} cm", fontsize=7, pad=-4)
    fig.subplots_adjust(0, 0, 1, 0.97, 0.0, 0.12)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    plt.close(fig)


def main() -> None:
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path("docs/objects_contact_sheet.png")
    per_class = int(sys.argv[2]) if len(sys.argv) > 2 else 3
    render(out, per_class)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
