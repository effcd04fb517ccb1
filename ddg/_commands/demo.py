"""``ddg demo``: the headless main job until the viewer exists.

Builds a scene, renders its single view I0, computes the cloud's surface features and writes one
picture: the depth image, the EM's three input channels, and the world-frame cloud coloured by
mean curvature.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import tyro

from ddg._commands._output import check_suffix, emit_json
from ddg._commands._source import ObjectSource


@dataclasses.dataclass
class Demo:
    """Build a scene, capture its views and write a picture of the first view's cloud."""

    source: tyro.conf.OmitArgPrefixes[ObjectSource] = dataclasses.field(
        default_factory=lambda: ObjectSource(object="mug_000")
    )
    seed: int = 0
    """Scene seed."""
    out: Path = Path("out/demo.png")
    """Where to write the picture (PNG)."""
    json: bool = False
    """Print a JSON summary instead of text."""

    def run(self) -> int:
        from ddg.capture import capture_scene
        from ddg.errors import SensingError
        from ddg.scene import sample_scene
        from ddg.sensing import em_image, estimate_features

        check_suffix(self.out, (".png",), "a PNG picture")
        obj, config = self.source.load()
        scene = sample_scene(obj, self.seed, config)
        cap = capture_scene(scene, obj)
        if not cap.views:
            raise SensingError(f"every view of {scene.scene_id} has < 250 object points")
        first = cap.views[0]
        feats = estimate_features(first.cloud.points, viewpoint=first.view.position)
        img = em_image(first.frame)
        _write_picture(self.out, scene, cap, first, feats, img)
        summary = {
            "scene": scene.to_dict(),
            "view": first.view_id,
            "points": len(first.cloud),
            "valid_features": int(feats.valid.sum()),
            "kept_views": [v.view_id for v in cap.views],
            "discarded_views": list(cap.discarded),
            "picture": str(self.out),
        }
        if self.json:
            emit_json(summary)
        else:
            print(
                f"{scene.scene_id}: view {first.view_id} has {len(first.cloud)} object points "
                f"({summary['valid_features']} with features); kept {len(cap.views)} of 20 views"
            )
            print(f"wrote {self.out}")
        return 0


def _write_picture(path: Path, scene, cap, first, feats, img) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path.parent.mkdir(parents=True, exist_ok=True)
    fig = plt.figure(figsize=(18, 4.6))
    ax = fig.add_subplot(1, 5, 1)
    d = np.where(first.frame.depth > 0, first.frame.depth, np.nan)
    ax.imshow(d, cmap="viridis")
    ax.set_title(f"depth, view {first.view_id} (m)")
    ax.axis("off")
    for i, name in enumerate(["EM: distance / 1.4 m", "EM: tanh(H·0.02)", "EM: tanh(K·0.02²)"]):
        ax = fig.add_subplot(1, 5, 2 + i)
        ax.imshow(img[..., i], cmap="magma" if i else "gray")
        ax.set_title(name)
        ax.axis("off")
    ax = fig.add_subplot(1, 5, 5, projection="3d")
    ok = feats.valid
    p = feats.points[ok]
    h = np.clip(feats.mean_curvature[ok], -60, 60)
    ax.scatter(p[:, 0], p[:, 1], p[:, 2], c=h, s=1, cmap="coolwarm")
    ax.set_title(f"{scene.cls} cloud (world), mean curvature")
    ax.set_box_aspect((1, 1, 1))
    c = p.mean(axis=0)
    r = 0.12
    ax.set_xlim(c[0] - r, c[0] + r)
    ax.set_ylim(c[1] - r, c[1] + r)
    ax.set_zlim(max(c[2] - r, -0.01), c[2] + r)
    fig.suptitle(
        f"{scene.scene_id}: scale {scene.scale:.2f}, mass {scene.mass:.3f} kg, "
        f"friction {scene.friction:.2f}"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
