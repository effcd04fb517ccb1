"""Static layers of a scene: table, object, cameras with depth, clouds, GM candidates, densities.

Entity paths (under ``root``, default ``world``; world z up, metres)::

    world                          ViewCoordinates RIGHT_HAND_Z_UP
    world/table                    Mesh3D, top face at z = 0
    world/object                   Transform3D T_world_object + Mesh3D (object frame, scaled)
    world/cameras/view_07          Transform3D + Pinhole (a frustum in 3-D views)
    world/cameras/view_07/depth    EncodedDepthImage (PNG) of the DDG crop (a 3-D view shows it
                                   as a back-projected cloud: leave it out of those)
    world/clouds/view_07           Points3D, world frame (cropped around the object when asked)
    world/candidates/rank_03       Mesh3D of the posed hand at its grasp (the best ``full``
                                   ranks), coloured by score, + AnyValues (score, ...)
    world/candidates/more/rank_45  the other ranks: LineStrips3D of the hand's skeleton
    world/candidates/rank_03/approach   LineStrips3D through the waypoint positions (full ranks)
    world/densities/<link>         Points3D, radius ∝ √weight
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import rerun as rr
import trimesh

from ddg.errors import ConfigError, SensingError
from ddg.geometry import matrix_to_quat
from ddg.record._style import rank_name, score_colors, view_name
from ddg.sensing import CROP_ROI, DDG_MAX_RANGE, EM_SIZE, View, ddg_depth_from_png, table_mesh

__all__ = [
    "DEPTH_METER",
    "FULL_MESHES",
    "crop_pinhole",
    "crop_radius",
    "eye_on_object",
    "object_sphere",
    "scene_framing",
    "log_candidates",
    "log_densities",
    "log_scene",
    "mesh3d",
]

#: DepthImage units per metre: the DDG PNG quantisation (65535 steps over 1.4 m), kept as uint16.
DEPTH_METER = 65535.0 / DDG_MAX_RANGE

#: Candidates drawn as full hand meshes by default (the best ranks); the rest are skeletons,
#: which keep each candidate's colour at ~1 % of a mesh's bytes (issue #18: a mesh per
#: candidate made a 100-candidate recording 35 MB).
FULL_MESHES = 10

# The DDG image is the camera image flipped on both axes: a 180° turn about the optical axis.
_FLIP = np.diag([-1.0, -1.0, 1.0, 1.0])


def mesh3d(mesh: trimesh.Trimesh, color=None) -> rr.Mesh3D:
    """A rerun Mesh3D of a trimesh (its own frame), with vertex normals for smooth shading."""
    return rr.Mesh3D(
        vertex_positions=np.asarray(mesh.vertices, np.float32),
        triangle_indices=np.asarray(mesh.faces, np.uint32),
        vertex_normals=np.asarray(mesh.vertex_normals, np.float32),
        albedo_factor=color,
    )


def _transform(T: np.ndarray) -> rr.Transform3D:
    q = matrix_to_quat(T[:3, :3])
    return rr.Transform3D(translation=T[:3, 3], quaternion=rr.Quaternion(xyzw=q[[1, 2, 3, 0]]))


def crop_pinhole(view: View) -> tuple[np.ndarray, rr.Pinhole]:
    """The stored (224, 224) DDG image's camera: T_world_crop (4, 4) and its Pinhole.

    The crop is the ``CROP_ROI`` of the full image, flipped on both axes and scaled by
    224 / 460, so its camera is the view's turned 180° about z with scaled focal lengths and the
    principal point moved with the crop (rerun measures pixels from the image corner).
    """
    k = view.intrinsics
    x, y, w, h = CROP_ROI
    if (k.width, k.height) != (640, 480):
        raise SensingError(
            f"view {view.view_id}: DDG crops need a 640x480 camera; got {k.width}x{k.height}"
        )
    s = EM_SIZE / w
    pinhole = rr.Pinhole(
        focal_length=[s * k.fx, s * k.fy],
        principal_point=[s * (x + w - k.cx - 0.5), s * (y + h - k.cy - 0.5)],
        resolution=[EM_SIZE, EM_SIZE],
        camera_xyz=rr.ViewCoordinates.RDF,
        image_plane_distance=0.04,
    )
    return view.T_world_cam @ _FLIP, pinhole


def object_sphere(
    object_mesh: trimesh.Trimesh | None, T_world_object: np.ndarray, cloud: np.ndarray | None
) -> tuple[np.ndarray, float]:
    """(centre (3,), radius m) of a sphere around the object, world frame: from its mesh's
    bounds when there is one, else from the cloud's points above the table (z > 5 mm)."""
    T = np.asarray(T_world_object, np.float64)
    if object_mesh is not None and len(object_mesh.vertices):
        lo, hi = np.asarray(object_mesh.bounds, np.float64)
        return T[:3, :3] @ ((lo + hi) / 2) + T[:3, 3], float(np.linalg.norm(hi - lo) / 2)
    p = np.asarray(cloud if cloud is not None else np.zeros((0, 3)), np.float64).reshape(-1, 3)
    p = p[p[:, 2] > 0.005]
    if not len(p):
        return T[:3, 3].copy(), 0.1
    lo, hi = p.min(axis=0), p.max(axis=0)
    return (lo + hi) / 2, float(np.linalg.norm(hi - lo) / 2)


def crop_radius(object_radius: float) -> float:
    """How far from the object's centre the logged clouds reach: the object and a ring of
    table around it (m)."""
    return 2.0 * float(object_radius) + 0.05


def eye_on_object(
    centre: np.ndarray, radius: float, toward: np.ndarray, min_distance: float = 0.3
) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """(eye, look target) of a 3-D view that frames an object: the eye on the line from the
    object's centre towards ``toward`` (the seed camera, so the view matches its depth image),
    ``max(4 radius, min_distance)`` away, where the object fills about half the view's height.
    """
    c = np.asarray(centre, np.float64)
    d = np.asarray(toward, np.float64) - c
    n = np.linalg.norm(d)
    d = d / n if n > 1e-9 else np.array([1.0, 0.0, 1.0]) / np.sqrt(2.0)
    eye = c + max(4.0 * float(radius), min_distance) * d
    return tuple(float(x) for x in eye), tuple(float(x) for x in c)


def scene_framing(
    object_mesh: trimesh.Trimesh | None,
    T_world_object: np.ndarray,
    views: Sequence[View],
    clouds: Sequence[np.ndarray] | None,
    view_id: int,
):
    """(eye, look, crop) of a recording whose seed view is ``view_id``: the 3-D views' start
    (:func:`eye_on_object`, from the seed camera's side) and ``log_scene``'s cloud crop."""
    vids = [int(v.view_id) for v in views]
    k = vids.index(int(view_id)) if int(view_id) in vids else None
    cloud = clouds[k] if k is not None and clouds is not None else None
    centre, radius = object_sphere(object_mesh, T_world_object, cloud)
    toward = views[k].position if k is not None else centre + np.array([0.5, 0.0, 0.5])
    eye, look = eye_on_object(centre, radius, toward)
    return eye, look, (centre, crop_radius(radius))


def _depth_png(z16: np.ndarray) -> bytes:
    import io

    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(z16).save(buf, format="PNG", compress_level=1)  # 4x faster than 6, 7 % larger
    return buf.getvalue()


def log_scene(
    rec: rr.RecordingStream,
    *,
    object_mesh: trimesh.Trimesh | None,
    T_world_object: np.ndarray,
    views: Sequence[View] = (),
    depth: np.ndarray | None = None,
    clouds: Sequence[np.ndarray] | None = None,
    crop: tuple[np.ndarray, float] | None = None,
    root: str = "world",
) -> None:
    """Log the static scene.

    Args:
        object_mesh: the object in its (scaled) object frame, m; None logs no mesh.
        T_world_object: (4, 4) object pose.
        views: the kept camera views.
        depth: (V, 224, 224) uint16 DDG-encoded images (euclidean range) of ``views``, or None;
            logged as PNG-encoded z-depth.
        clouds: V point clouds (P_i, 3) float32, world frame, m, or None.
        crop: (centre (3,), radius m): keep only cloud points that near the object, so the
            table's points do not fill the view (the table is drawn as a mesh).
    """
    if depth is not None and len(depth) != len(views):
        raise ConfigError(f"{len(views)} views but {len(depth)} depth images")
    if clouds is not None and len(clouds) != len(views):
        raise ConfigError(f"{len(views)} views but {len(clouds)} clouds")
    rec.log(root, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    rec.log(f"{root}/table", mesh3d(table_mesh(), color=(200, 190, 170, 255)), static=True)
    rec.log(f"{root}/object", _transform(np.asarray(T_world_object, np.float64)), static=True)
    if object_mesh is not None:
        rec.log(f"{root}/object", mesh3d(object_mesh, color=(120, 160, 220, 255)), static=True)
    for k, view in enumerate(views):
        path = f"{root}/cameras/{view_name(view.view_id)}"
        T, pinhole = crop_pinhole(view)
        rec.log(path, _transform(T), pinhole, static=True)
        if depth is not None:
            z = ddg_depth_from_png(depth[k], view.intrinsics, kind="z")
            z16 = np.round(np.clip(z, 0.0, DDG_MAX_RANGE) * DEPTH_METER).astype(np.uint16)
            rec.log(f"{path}/depth", rr.EncodedDepthImage(_depth_png(z16),
                    media_type="image/png", meter=DEPTH_METER), static=True)  # fmt: skip
        if clouds is not None and len(clouds[k]):
            p = np.asarray(clouds[k], np.float32).reshape(-1, 3)
            if crop is not None:
                centre, radius = crop
                p = p[np.linalg.norm(p - np.asarray(centre, np.float32), axis=1) <= radius]
            rec.log(
                f"{root}/clouds/{view_name(view.view_id)}",
                rr.Points3D(p, radii=0.0015, colors=score_colors(p[:, 2])),
                static=True,
            )


def log_candidates(
    rec: rr.RecordingStream,
    hand,
    waypoints: np.ndarray,
    scores: np.ndarray,
    *,
    extra: Mapping[str, Sequence] | None = None,
    alpha: int = 140,
    full: int | None = FULL_MESHES,
    root: str = "world/candidates",
) -> list[str]:
    """Log M ranked grasps as posed hands (rank r = row r), coloured by score.

    Args:
        hand: the :class:`ddg.hands.Hand` of the waypoints.
        waypoints: (M, W, 7+D) world-frame trajectories (m, wxyz, rad); the last is the grasp.
        scores: (M,) the ranking's scores (higher = better).
        extra: per-candidate values shown with the score, e.g. ``{"grasp_id": ids}``.
        full: ranks below this are full hand meshes, the rest skeleton glyphs
            (:func:`ddg.hands.skeleton_segments`); None: every rank a mesh.

    Returns the M entity paths.
    """
    from ddg.hands import hand_meshes, skeleton_segments

    w = np.asarray(waypoints, np.float64)
    if w.ndim != 3 or len(w) != len(scores):
        raise ConfigError(f"waypoints must be (M, W, 7+D) with M = {len(scores)} scores; "
                          f"got {w.shape}")  # fmt: skip
    colors = score_colors(scores, alpha)
    n_full = len(w) if full is None else min(max(int(full), 0), len(w))
    meshes = hand_meshes(hand, w[:n_full, -1]) if n_full else []
    bones = skeleton_segments(hand, w[n_full:, -1]) if n_full < len(w) else None
    paths = []
    for r in range(len(w)):
        path = (
            f"{root}/{rank_name(r, len(w))}"
            if r < n_full
            else f"{root}/more/{rank_name(r, len(w))}"
        )
        values = {"rank": r, "score": float(scores[r])}
        values.update({k: _plain(v[r]) for k, v in (extra or {}).items()})
        if r < n_full:
            glyph = mesh3d(meshes[r], color=colors[r])
        else:
            glyph = rr.LineStrips3D(bones[r - n_full].astype(np.float32), radii=0.0012,
                                    colors=colors[r])  # fmt: skip
        rec.log(path, glyph, rr.AnyValues(**values), static=True)
        if r < n_full:  # the approach of the many would hide the object behind 100 lines
            rec.log(f"{path}/approach", rr.LineStrips3D([w[r, :, :3]], radii=0.001,
                    colors=colors[r]), static=True)  # fmt: skip
        paths.append(path)
    return paths


def _plain(v):
    """A numpy scalar / None as something AnyValues accepts."""
    if v is None:
        return "none"
    return v.item() if isinstance(v, np.generic) else v


def log_densities(
    rec: rr.RecordingStream,
    samples: Mapping[str, tuple[np.ndarray, np.ndarray]],
    *,
    max_radius: float = 0.004,
    root: str = "world/densities",
) -> None:
    """Log GM query densities: link → (positions (K, 3) m, weights (K,)), as from
    ``Proposals.query_samples(grasp_type)``; point radius ∝ √(weight / max weight)."""
    names = sorted(samples)
    hues = score_colors(np.arange(len(names), dtype=float))
    for name, color in zip(names, hues, strict=True):
        p, wt = samples[name]
        p, wt = np.asarray(p, np.float32).reshape(-1, 3), np.asarray(wt, np.float64).ravel()
        if len(p) != len(wt):
            raise ConfigError(f"density {name!r}: {len(p)} positions but {len(wt)} weights")
        if not len(p):
            continue
        r = max_radius * np.sqrt(wt / wt.max()) if wt.max() > 0 else np.full(len(wt), max_radius)
        rec.log(f"{root}/{name}", rr.Points3D(p, radii=r.astype(np.float32), colors=color),
                static=True)  # fmt: skip
