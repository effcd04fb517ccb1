"""01 — Generate a scene and look at it from a single view.

Samples a scene of a library object with the paper's domain randomisation (pose, scale, mass,
friction), renders its 20 views with the simulated Carmine 1.09, keeps those with at least 250
object points, and prints each kept view's cloud size and the curvature of its surface.

Run: ``.venv/bin/python examples/01_generate_scene.py``
"""

from __future__ import annotations

import numpy as np
import tyro

from ddg.capture import capture_scene
from ddg.objects import make_object
from ddg.scene import sample_scene
from ddg.sensing import estimate_features


def main(object_id: str = "mug_001", seed: int = 0) -> None:
    """Sample a scene, capture its views and print the kept views' clouds and curvature.

    Args:
        object_id: a library object (``ddg objects`` lists them).
        seed: the scene's randomisation seed.
    """
    obj = make_object(object_id)
    scene = sample_scene(obj, seed)
    print(
        f"{scene.scene_id}: scale {scene.scale:.3f}, mass {scene.mass:.3f} kg, "
        f"friction {scene.friction:.2f}"
    )
    capture = capture_scene(scene, obj)
    print(f"kept views {[v.view_id for v in capture.views]}, discarded {list(capture.discarded)}")
    for v in capture.views[:3]:
        f = estimate_features(v.cloud.points, viewpoint=v.view.position, query_voxel=0.003)
        h = np.nanmedian(f.mean_curvature)
        print(
            f"view {v.view_id}: {len(v.cloud)} points, {int(f.valid.sum())} features, "
            f"median mean curvature {h:.1f} 1/m"
        )


if __name__ == "__main__":
    tyro.cli(main)
