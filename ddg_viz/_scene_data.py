"""What the panels draw for one scene, loaded once from the store and shared read-only.

A :class:`SceneBundle` is data, not a selection: sessions hold a reference to one and keep
their own view / candidate / replay choices. :class:`Candidates` is the set of grasps the
Generative-model and Rank panels show (a scene's stored grasps, or a live GM1 proposal).
"""

from __future__ import annotations

import dataclasses
import threading
from collections import OrderedDict
from functools import cached_property

import numpy as np
import trimesh

from ddg.data import EM_SCORE_COLUMNS, Dataset
from ddg.gm import GRASP_TYPES
from ddg.scene import Scene
from ddg.sensing import View, crop_source_pixels, ddg_depth_from_png

_SCENE_FIELDS = ("position", "quat_wxyz", "scale", "mass", "friction", "seed")


@dataclasses.dataclass(frozen=True, eq=False)
class Candidates:
    """M grasps of one scene: waypoints (M, 10, 7+D) world frame, and their labels.

    ``outcome`` / ``cause`` are None entries for live proposals that were never simulated;
    ``grasp_id`` is -1 for those.
    """

    waypoints: np.ndarray
    grasp_type: np.ndarray
    likelihood: np.ndarray
    gm_rank: np.ndarray
    outcome: list
    cause: list
    grasp_id: np.ndarray
    view_id: np.ndarray
    stored_em: dict[str, np.ndarray]
    source: str = "store"
    proposals: object | None = None
    proposing_view: int = 0
    """The view GM1 proposed these grasps from: I0 (view 0) for stored grasps, the shown view
    for a live proposal. Each grasp's ``view_id`` is the view it is paired with for the EM."""

    def __len__(self) -> int:
        return len(self.likelihood)

    def proposed_from(self, i: int) -> int:
        """The view candidate ``i`` was proposed from (the same for all of a scene's grasps)."""
        return self.proposing_view

    def type_name(self, i: int) -> str:
        return GRASP_TYPES[int(self.grasp_type[i])]

    @property
    def success(self) -> np.ndarray:
        """(M,) float: 1 success, 0 failure/collided, NaN unknown."""
        return np.array(
            [np.nan if o is None else float(o == "success") for o in self.outcome], np.float64
        )


class SceneBundle:
    """One scene's arrays, index rows and derived layers (cloud colours, object mesh)."""

    def __init__(self, ds: Dataset, scene_id: str) -> None:
        self.scene_id = scene_id
        arrays = ds.scene_arrays(scene_id)
        self.row: dict = arrays["row"]
        self.views: list[View] = arrays["views"]
        self._depth = arrays["depth"]
        self._clouds = arrays["clouds"]
        cols = ["grasp_id", "grasp_type", "view_id", "likelihood", "gm_rank", "outcome"]
        cols += ["cause", *EM_SCORE_COLUMNS]
        t = ds.grasps(f"scene_id = '{scene_id.replace(chr(39), chr(39) * 2)}'", cols)
        g = {c: t.column(c).to_pylist() for c in cols}
        order = np.argsort(np.asarray(g["grasp_id"], np.int64))
        ids = np.asarray(arrays["grasp_ids"], np.int64)
        pos = {int(gid): k for k, gid in enumerate(np.asarray(g["grasp_id"])[order])}
        take = np.array([order[pos[int(i)]] for i in ids if int(i) in pos], np.int64)

        def col(name, dtype=None):
            v = [g[name][k] for k in take]
            return np.asarray(v, dtype) if dtype else v

        def em(name):
            v = np.array([np.nan if x is None else x for x in col(name)], np.float64)
            return v

        stored_em = {n.upper(): em(n) for n in EM_SCORE_COLUMNS if np.isfinite(em(n)).any()}
        self.candidates = Candidates(
            waypoints=np.asarray(arrays["traj_world"], np.float64)[: len(take)],
            grasp_type=col("grasp_type", np.int64),
            likelihood=col("likelihood", np.float64),
            gm_rank=col("gm_rank", np.int64),
            outcome=col("outcome"),
            cause=col("cause"),
            grasp_id=col("grasp_id", np.int64),
            view_id=col("view_id", np.int64),
            stored_em=stored_em,
        )

    @cached_property
    def scene(self) -> Scene:
        r = self.row
        return Scene(
            scene_id=r["scene_id"],
            object_id=r["object_id"],
            cls=r["class"],
            split=r["split"],
            **{k: (tuple(r[k]) if isinstance(r[k], list) else r[k]) for k in _SCENE_FIELDS},
        )

    @cached_property
    def object_mesh_local(self) -> trimesh.Trimesh | None:
        """The object's mesh in its (scaled) object frame, None when it cannot be rebuilt."""
        from ddg.objects import make_object

        try:
            mesh = make_object(self.row["object_id"]).mesh.copy()
        except Exception:  # noqa: BLE001 - a non-library object: the app shows the cloud only
            return None
        mesh.apply_scale(float(self.row["scale"]))
        return mesh

    @cached_property
    def object_mesh(self) -> trimesh.Trimesh | None:
        """The object's mesh placed in the world."""
        m = self.object_mesh_local
        return None if m is None else m.copy().apply_transform(self.scene.T_world_object)

    def object_extent(self) -> tuple[np.ndarray, float]:
        """(centre (3,), radius) of the object in the world: its mesh's bounds, else the first
        view's cloud, else a 5 cm ball at the scene's position."""
        m = self.object_mesh
        if m is not None:
            lo, hi = m.bounds
        elif self.views and len(self.cloud(self.view_ids[0])):
            pts = self.cloud(self.view_ids[0])
            lo, hi = pts.min(axis=0), pts.max(axis=0)
        else:
            c = np.asarray(self.row["position"], np.float64)
            return c, 0.05
        lo, hi = np.asarray(lo, np.float64), np.asarray(hi, np.float64)
        return (lo + hi) / 2, float(np.linalg.norm(hi - lo) / 2)

    @property
    def view_ids(self) -> list[int]:
        return [v.view_id for v in self.views]

    def view(self, view_id: int) -> View:
        return self.views[self.view_ids.index(view_id)]

    def cloud(self, view_id: int) -> np.ndarray:
        """(P, 3) float32 world points of a kept view (stored, else back-projected depth)."""
        k = self.view_ids.index(view_id)
        if self._clouds is not None:
            return np.asarray(self._clouds[k], np.float32)
        return _backproject(self._depth[k], self.views[k])

    def depth_image(self, view_id: int) -> np.ndarray:
        return self._depth[self.view_ids.index(view_id)]

    def em_image(self, view_id: int) -> np.ndarray:
        """(224, 224, 3) float32 EM input of a view, from its stored DDG depth PNG (cached)."""
        img = self._em_images.get(view_id)
        if img is None:
            from ddg.sensing import em_image_from_ddg

            img = em_image_from_ddg(self.depth_image(view_id), self.view(view_id).intrinsics)
            self._em_images[view_id] = img
        return img

    @cached_property
    def _em_images(self) -> dict:
        return {}

    @cached_property
    def _features(self) -> dict:
        return {}

    def cloud_colours(self, view_id: int, mode: str) -> np.ndarray:
        """(P, 3) uint8 colours of a view's cloud by ``depth``, ``curvature`` or ``normal``."""
        from ddg_viz._colors import normal_rgb, ramp

        pts = self.cloud(view_id)
        if mode == "depth":
            T = self.view(view_id).T_world_cam
            z = (pts - T[:3, 3]) @ T[:3, 2]
            return ramp(-z)
        feats = self._features.get(view_id)
        if feats is None:
            from ddg.sensing import estimate_features

            feats = estimate_features(pts, viewpoint=self.view(view_id).T_world_cam[:3, 3])
            self._features[view_id] = feats
        if mode == "normal":
            return normal_rgb(feats.normals)
        k = np.asarray(feats.k1, np.float64) + np.asarray(feats.k2, np.float64)
        ok = np.isfinite(k)
        lo, hi = np.percentile(k[ok], [5, 95]) if ok.any() else (0.0, 1.0)
        return ramp(k, float(lo), float(hi))


def _backproject(depth_png: np.ndarray, view: View) -> np.ndarray:
    """World points of a (224, 224) DDG-encoded depth image, on the view's crop rays."""
    z = ddg_depth_from_png(depth_png, view.intrinsics, kind="z")
    rows, cols = crop_source_pixels(flip=True)
    vv, uu = np.meshgrid(rows.astype(np.float64), cols.astype(np.float64), indexing="ij")
    k = view.intrinsics
    ok = z > 0
    x = (uu[ok] - k.cx) / k.fx * z[ok]
    y = (vv[ok] - k.cy) / k.fy * z[ok]
    p_cam = np.stack([x, y, z[ok]], axis=1)
    T = view.T_world_cam
    return (p_cam @ T[:3, :3].T + T[:3, 3]).astype(np.float32)


class BundleCache:
    """A small LRU of SceneBundles shared by all sessions (they are read-only)."""

    def __init__(self, size: int = 8) -> None:
        self.size = size
        self._items: OrderedDict[str, SceneBundle] = OrderedDict()
        self._lock = threading.Lock()

    def get(self, ds: Dataset, scene_id: str) -> SceneBundle:
        with self._lock:
            if scene_id in self._items:
                self._items.move_to_end(scene_id)
                return self._items[scene_id]
        bundle = SceneBundle(ds, scene_id)
        with self._lock:
            self._items[scene_id] = bundle
            while len(self._items) > self.size:
                self._items.popitem(last=False)
        return bundle
