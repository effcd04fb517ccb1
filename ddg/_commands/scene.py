"""``ddg scene``: sample a scene of an object and capture its views."""

from __future__ import annotations

import dataclasses

import tyro

from ddg._commands._output import emit_json, emit_table
from ddg._commands._source import ObjectSource


@dataclasses.dataclass
class SceneCommand:
    """Sample a scene (pose, scale, mass, friction) and render its 20 single views."""

    source: tyro.conf.OmitArgPrefixes[ObjectSource] = dataclasses.field(
        default_factory=ObjectSource
    )
    seed: int = 0
    """Scene seed: the same seed gives the same scene and views, bit for bit."""
    views: int = 20
    """Views to render (paper: 20; those with < 250 object points are discarded)."""
    json: bool = False
    """Print JSON instead of text."""

    def run(self) -> int:
        from ddg.capture import capture_scene
        from ddg.scene import sample_scene

        obj, config = self.source.load()
        scene = sample_scene(obj, self.seed, config)
        cap = capture_scene(scene, obj, n_views=self.views)
        rows = [
            {
                "view": v.view_id,
                "points": len(v.cloud),
                "distance_m": float(((v.view.position - scene.position) ** 2).sum() ** 0.5),
            }
            for v in cap.views
        ]
        if self.json:
            emit_json({"scene": scene.to_dict(), "views": rows, "discarded": list(cap.discarded)})
            return 0
        d = scene.to_dict()
        print(
            f"scene {d['scene_id']}: {d['cls']} {d['object_id']} ({d['split']}), scale "
            f"{d['scale']:.3f}, mass {d['mass']:.3f} kg, friction {d['friction']:.2f}"
        )
        emit_table(rows)
        print(f"kept {len(cap.views)} of {self.views} views; discarded {list(cap.discarded)}")
        return 0
