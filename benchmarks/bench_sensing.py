"""Per-view cost of the sensing pipeline: depth render, cloud, surface features, EM image.

Run on one core (the goal is stated per core):

    OMP_NUM_THREADS=1 PYTHONPATH=. .venv/bin/python benchmarks/bench_sensing.py [--views 20]
    PYTHONPATH=. .venv/bin/python benchmarks/bench_sensing.py \
        --figure docs/sensing_depth_and_cloud.png

The machine is shared and noisy, so each stage is also reported as a ratio against a baseline
timed in the same run: the render against a bare open3d ``cast_rays`` of the same rays, the
features against a naive per-point Python loop (cKDTree ball + numpy lstsq) extrapolated from
a small subset.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import open3d as o3d
import trimesh
from scipy.spatial import cKDTree

from ddg.sensing import (
    OBJECT_LABEL,
    TABLE_LABEL,
    DepthRenderer,
    em_image,
    estimate_features,
    frame_to_cloud,
    sample_views,
    table_mesh,
)

GOAL_S = 0.1
QUERY_VOXEL = 0.003


def mug_mesh() -> trimesh.Trimesh:
    """A mug-sized test shape on the table: r = 4 cm, 10 cm tall cylinder with a torus handle."""
    try:
        from ddg.objects import generate

        return generate("mug", 0).mesh
    except Exception:  # the object library may not exist yet; fall back to our own shape
        pass
    body = trimesh.creation.cylinder(radius=0.04, height=0.10, sections=64)
    body.apply_translation((0.0, 0.0, 0.05))
    handle = trimesh.creation.torus(
        major_radius=0.03, minor_radius=0.008, major_sections=48, minor_sections=16
    )
    handle.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, (1, 0, 0)))
    handle.apply_translation((0.045, 0.0, 0.05))
    return trimesh.util.concatenate([body, handle])


def naive_features(points: np.ndarray, radius: float) -> None:
    """Baseline: one Python iteration per point, ball query + PCA + lstsq quadric."""
    tree = cKDTree(points)
    for p in points:
        nb = points[tree.query_ball_point(p, radius)]
        c = nb - nb.mean(axis=0)
        _, vec = np.linalg.eigh(c.T @ c)
        loc = (nb - p) @ vec[:, ::-1]
        x, y, h = loc[:, 0], loc[:, 1], loc[:, 2]
        A = np.stack([x * x, x * y, y * y, x, y, np.ones_like(x)], axis=1)
        coef = np.linalg.lstsq(A, h, rcond=None)[0]
        np.linalg.eigvalsh(np.array([[2 * coef[0], coef[1]], [coef[1], 2 * coef[2]]]))


def bench(n_views: int, seed: int) -> None:
    renderer = DepthRenderer([(table_mesh(), TABLE_LABEL), (mug_mesh(), OBJECT_LABEL)], nthreads=1)
    views = sample_views(seed, (0.0, 0.0, 0.05), n_views)
    rng = np.random.default_rng(seed)
    t = {k: [] for k in ("cast", "render", "cloud", "features", "em", "naive_pp")}
    npts, nfeat = [], []
    for view in views:
        rays = o3d.core.Tensor(renderer.world_rays(view))
        t0 = time.perf_counter()
        renderer._scene.cast_rays(rays, nthreads=1)
        t1 = time.perf_counter()
        frame = renderer.render(view, rng, noise=True)
        t2 = time.perf_counter()
        cloud = frame_to_cloud(frame, rng)
        t3 = time.perf_counter()
        feats = estimate_features(cloud.points, viewpoint=cloud.viewpoint, query_voxel=QUERY_VOXEL)
        t4 = time.perf_counter()
        em_image(frame)
        t5 = time.perf_counter()
        sub = cloud.points[:: max(1, len(cloud) // 100)].astype(np.float64)
        naive_features(sub, 0.015)
        t6 = time.perf_counter()
        for k, v in zip(t, (t1 - t0, t2 - t1, t3 - t2, t4 - t3, t5 - t4), strict=False):
            t[k].append(v)
        t["naive_pp"].append((t6 - t5) / len(sub))
        npts.append(len(cloud))
        nfeat.append(len(feats))
    med = {k: float(np.median(v)) for k, v in t.items()}
    naive = med["naive_pp"] * float(np.median(nfeat))
    core = med["render"] + med["cloud"] + med["features"]
    print(f"{n_views} views of a mug-like shape, one thread; medians per view")
    print(
        f"  object points per view: median {int(np.median(npts))} (min {min(npts)}, "
        f"max {max(npts)}); feature points after {QUERY_VOXEL * 1e3:.0f} mm voxel: "
        f"median {int(np.median(nfeat))}"
    )
    print(f"  baseline open3d cast_rays      {med['cast'] * 1e3:7.1f} ms")
    print(
        f"  depth render (noise on)        {med['render'] * 1e3:7.1f} ms  "
        f"= {med['render'] / med['cast']:.2f}x bare cast_rays"
    )
    print(f"  cloud (segment + world + calib){med['cloud'] * 1e3:7.1f} ms")
    print(
        f"  features (normals, k1, k2, q)  {med['features'] * 1e3:7.1f} ms  "
        f"= {naive / med['features']:.0f}x faster than the per-point loop "
        f"(~{naive * 1e3:.0f} ms extrapolated)"
    )
    print(f"  em_image (224x224x3)           {med['em'] * 1e3:7.1f} ms")
    print(
        f"  render + cloud + features      {core * 1e3:7.1f} ms  (goal <= {GOAL_S * 1e3:.0f} ms:"
        f" {'met' if core <= GOAL_S else 'MISSED'})"
    )
    print(
        f"  total incl. em_image           {(core + med['em']) * 1e3:7.1f} ms  "
        f"= {(core + med['em']) / med['cast']:.1f}x bare cast_rays"
    )


def figure(path: Path, seed: int) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    renderer = DepthRenderer([(table_mesh(), TABLE_LABEL), (mug_mesh(), OBJECT_LABEL)])
    view = sample_views(seed, (0.0, 0.0, 0.05), 1)[0]
    frame = renderer.render(view, seed)
    cloud = frame_to_cloud(frame, seed)
    feats = estimate_features(cloud.points, viewpoint=cloud.viewpoint, query_voxel=QUERY_VOXEL)
    em = em_image(frame)
    fig = plt.figure(figsize=(16, 8.5))
    ax = fig.add_subplot(2, 3, 1)
    im = ax.imshow(np.where(frame.depth > 0, frame.depth, np.nan), cmap="viridis")
    ax.add_patch(plt.Rectangle((90, 10), 460, 460, fill=False, ec="r", lw=1))
    ax.set_title("depth (m), noise on; red: EM crop")
    fig.colorbar(im, ax=ax, shrink=0.8)
    for i, (name, cmap, lim) in enumerate(
        [
            ("EM ch0: range / 1.4 m", "viridis", (0, 1)),
            ("EM ch1: tanh(H·2 cm)", "RdBu_r", (-1, 1)),
            ("EM ch2: tanh(K·(2 cm)²)", "RdBu_r", (-1, 1)),
        ]
    ):
        ax = fig.add_subplot(2, 3, 2 + i if i < 2 else 4)
        im = ax.imshow(em[..., i], cmap=cmap, vmin=lim[0], vmax=lim[1])
        ax.set_title(name)
        fig.colorbar(im, ax=ax, shrink=0.8)
    for j, (vals, title) in enumerate(
        [
            (cloud.points[:, 2], "world cloud, coloured by z (m)"),
            (None, "features: k1 (1/m), 3 mm voxel"),
        ]
    ):
        ax = fig.add_subplot(2, 3, 5 + j, projection="3d")
        if vals is None:
            f = feats.compact()
            sc = ax.scatter(*f.points.T, c=np.clip(f.k1, -10, 60), s=2, cmap="plasma")
        else:
            sc = ax.scatter(*cloud.points[::2].T, c=vals[::2], s=1, cmap="viridis")
        ax.scatter(*view.position, c="k", marker="^", s=40)
        ax.set_xlim(-0.08, 0.08)
        ax.set_ylim(-0.08, 0.08)
        ax.set_zlim(0.0, 0.16)
        ax.set_box_aspect((1, 1, 1))
        ax.set_title(title)
        ax.set_xlabel("x")
        ax.set_ylabel("y")
        fig.colorbar(sc, ax=ax, shrink=0.6)
    fig.suptitle(
        f"mug-like shape on the table, view at {np.round(view.position, 2).tolist()} m, "
        f"{len(cloud)} object points"
    )
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=80)
    print(f"wrote {path}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--views", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--figure", type=Path, default=None, help="write the docs picture instead")
    args = ap.parse_args()
    if args.figure is not None:
        figure(args.figure, args.seed)
    else:
        bench(args.views, args.seed)


if __name__ == "__main__":
    main()
