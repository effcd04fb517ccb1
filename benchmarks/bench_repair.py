"""Mesh repair per defect: surface deviation, time, and the ratio to the plain trimesh repair.

Run: ``.venv/bin/python benchmarks/bench_repair.py``. Each mesh of ``ddg.objects._defects`` goes
through :func:`ddg.objects.repair_mesh`; the baseline, measured in the same run on the same mesh,
is trimesh's own repair (merge vertices, fill holes, fix normals: what ddg did before), which is
fast but leaves most of these meshes open. Deviation is from the original outer surface to the
repaired one (20k samples).
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import time  # noqa: E402

import trimesh  # noqa: E402

from ddg.objects import repair_mesh  # noqa: E402
from ddg.objects._defects import DEFECTS, defective_mesh  # noqa: E402


def _trimesh_repair(mesh: trimesh.Trimesh) -> bool:
    m = mesh.copy()
    m.merge_vertices()
    m.update_faces(m.nondegenerate_faces())
    trimesh.repair.fill_holes(m)
    trimesh.repair.fix_normals(m)
    return bool(m.is_watertight and m.body_count == 1)


def _best(fn, n: int = 3):
    best, out = float("inf"), None
    for _ in range(n):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best, out


def main() -> None:
    repair_mesh(defective_mesh("stacked_can"))  # imports and first-call set-up out of the timings
    print(f"{'mesh':20s} {'faces':>6s} {'stage':9s} {'max mm':>7s} {'mean mm':>7s} "
          f"{'time s':>7s} {'trimesh s':>9s} {'ratio':>6s}  trimesh closes it")  # fmt: skip
    for name in DEFECTS:
        mesh = defective_mesh(name)
        t_base, closed = _best(lambda m=mesh: _trimesh_repair(m))
        t, (_, rep) = _best(lambda m=mesh, n=name: repair_mesh(m, n))
        print(f"{name:20s} {len(mesh.faces):6d} {rep.stage:9s} {rep.max_deviation_m * 1e3:7.3f} "
              f"{rep.mean_deviation_m * 1e3:7.3f} {t:7.3f} {t_base:9.3f} {t / t_base:6.1f}  "
              f"{'yes' if closed else 'no'}")  # fmt: skip


if __name__ == "__main__":
    main()
