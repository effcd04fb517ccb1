"""Single-view capture of a scene: the table, the object and its stand, seen by 20 cameras.

Follows the paper's "Data Collection Methodology", steps 2, 3 and 6: views are sampled around the
object (elevation 30–57°, azimuth U[0, 2π]), each rendered by the simulated Carmine 1.09, turned
into a world-frame object cloud with the calibration offset, and a view with fewer than 250
object points is discarded. View 0 is the generating view I0 when it survives.

Seeds: views, sensor noise and calibration noise derive from the scene's seed and the view id
alone, so any one view can be re-rendered without the others, bit for bit.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

import numpy as np

from ddg.errors import SensingError
from ddg.sensing import (
    MIN_OBJECT_POINTS,
    OBJECT_LABEL,
    TABLE_LABEL,
    Cloud,
    DepthFrame,
    DepthRenderer,
    View,
    frame_to_cloud,
    sample_views,
    table_mesh,
)

if TYPE_CHECKING:
    import trimesh

    from ddg.objects import ObjectModel
    from ddg.scene import Scene

__all__ = [
    "FIXTURE_LABEL",
    "N_VIEWS",
    "CapturedView",
    "SceneCapture",
    "capture_scene",
    "object_centre",
    "render_view",
    "scene_meshes",
]

FIXTURE_LABEL = 2
N_VIEWS = 20


@dataclasses.dataclass(frozen=True, eq=False)
class CapturedView:
    """One kept view: its depth frame and its segmented world-frame object cloud."""

    frame: DepthFrame
    cloud: Cloud

    @property
    def view(self) -> View:
        return self.frame.view

    @property
    def view_id(self) -> int:
        return self.frame.view.view_id


@dataclasses.dataclass(frozen=True, eq=False)
class SceneCapture:
    """The kept views of a scene (in view-id order) and the ids of the discarded ones."""

    scene: Scene
    views: tuple[CapturedView, ...]
    discarded: tuple[int, ...]

    def view(self, view_id: int) -> CapturedView:
        """The kept view with this id; a discarded or unknown id is a SensingError."""
        for v in self.views:
            if v.view_id == view_id:
                return v
        kept = [v.view_id for v in self.views]
        raise SensingError(
            f"view {view_id} is not a kept view of {self.scene.scene_id}; kept: {kept}"
        )


def scene_meshes(scene: Scene, obj: ObjectModel) -> list[tuple[trimesh.Trimesh, int]]:
    """World-frame ``(mesh, label)`` pairs of the table, the object and its stand (if any)."""
    if obj.object_id != scene.object_id:
        raise SensingError(f"scene {scene.scene_id} is of {scene.object_id}, not {obj.object_id}")
    meshes = [(table_mesh(), TABLE_LABEL), (scene.place(obj.mesh), OBJECT_LABEL)]
    if obj.fixture is not None:
        meshes.append((scene.place(obj.fixture), FIXTURE_LABEL))
    return meshes


def object_centre(scene: Scene, obj: ObjectModel) -> np.ndarray:
    """(3,) world centre of the placed object's bounding box, metres (what the cameras aim at)."""
    b = scene.place(obj.mesh).bounds
    return 0.5 * (b[0] + b[1])


def capture_scene(
    scene: Scene,
    obj: ObjectModel,
    n_views: int = N_VIEWS,
    noise: bool = True,
    renderer: DepthRenderer | None = None,
    min_points: int = MIN_OBJECT_POINTS,
) -> SceneCapture:
    """Render ``n_views`` views of the scene and keep those with ≥ ``min_points`` object points."""
    renderer = renderer or DepthRenderer(scene_meshes(scene, obj))
    views = sample_views(np.random.default_rng([scene.seed, 0]), object_centre(scene, obj), n_views)
    kept, discarded = [], []
    for view in views:
        cv = render_view(scene, renderer, view, noise=noise)
        if len(cv.cloud) >= min_points:
            kept.append(cv)
        else:
            discarded.append(view.view_id)
    return SceneCapture(scene, tuple(kept), tuple(discarded))


def render_view(
    scene: Scene, renderer: DepthRenderer, view: View, noise: bool = True
) -> CapturedView:
    """Render one view of a scene with the noise streams that belong to its view id."""
    frame = renderer.render(
        view, rng=np.random.default_rng([scene.seed, 1, view.view_id]), noise=noise
    )
    cloud = frame_to_cloud(frame, np.random.default_rng([scene.seed, 2, view.view_id]))
    return CapturedView(frame, cloud)
