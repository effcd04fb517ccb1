"""GM timings on one core: GM1's query-density build per grasp model and its full 10 × 10
proposal; GM2's full 10 × 50 proposal and its model size, against GM1's in the same run.

Run: ``.venv/bin/python benchmarks/bench_gm.py``. The grasp models are the shipped GM1 (one per
demonstration); the cloud is view I0 of a test-split mug scene. Each figure is printed with its
goal and a ratio against a baseline measured in the same run.
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import time  # noqa: E402

import numpy as np  # noqa: E402

from ddg.capture import capture_scene  # noqa: E402
from ddg.gm import object_model, transfer  # noqa: E402
from ddg.gm._pretrained import default_gm1, default_gm2  # noqa: E402
from ddg.gm._query import DensityIndex  # noqa: E402
from ddg.hands import fk  # noqa: E402
from ddg.objects import make_object  # noqa: E402
from ddg.scene import sample_scene  # noqa: E402


def _best_of(fn, n: int) -> float:
    """Smallest wall time of n runs, s."""
    out = []
    for _ in range(n):
        t = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t)
    return min(out)


def main() -> None:
    gm1 = default_gm1()
    obj = make_object("mug_021")
    view = capture_scene(sample_scene(obj, 0), obj).views[0]
    pts, vp = view.cloud.points, view.view.position
    om = object_model(pts, vp)
    n_contacts = [len(m.contacts) for m in gm1.models]
    print(f"cloud {len(pts)} points, {len(om)} features; contact models per grasp model "
          f"{n_contacts}")  # fmt: skip
    model = max(gm1.models, key=lambda m: len(m.contacts))  # the slowest to transfer

    # A build is the transfer of every contact model plus the search's tree over their kernels.
    build = lambda m: DensityIndex([transfer(c, om, i) for i, c in enumerate(m.contacts)])  # noqa: E731
    t_build = _best_of(lambda: build(model), 10)
    t_all = _best_of(lambda: [build(m) for m in gm1.models], 3)
    print(
        f"query densities, largest grasp model ({len(model.contacts)} links): "
        f"{t_build * 1e3:.1f} ms; mean over the 10 models {t_all * 1e2:.1f} ms "
        "(goal <= 50 ms; paper < 0.5 s)"
    )

    qd = transfer(model.contacts[0], om, 0)
    poses = qd.sample(0, 1000)
    t_fast = _best_of(lambda: qd.evaluate(poses), 5)
    t_dense = _best_of(lambda: qd.evaluate_dense(poses), 3)
    print(
        f"query density evaluation, 1000 poses x {len(qd)} kernels: {t_fast * 1e3:.2f} ms "
        f"truncated vs {t_dense * 1e3:.1f} ms dense (x{t_dense / t_fast:.0f} faster)"
    )

    gm1.propose(pts, vp, 0, per_type=10)  # warm caches (hand model, FK tree)
    t_prop = _best_of(lambda: gm1.propose(pts, vp, 0, per_type=10), 3)
    n = gm1.params.n_candidates
    w = np.tile(np.concatenate([np.zeros(3), [1.0, 0, 0, 0], gm1.hand.open_config]), (n, 1))
    t_fk = _best_of(lambda: fk(gm1.hand, w), 20)
    print(
        f"proposal, 10 grasp models x 10 kept grasps: {t_prop:.2f} s (goal <= 5 s); "
        f"= {t_prop / t_fk:.0f} FK batches of {n} ({t_fk * 1e3:.2f} ms each)"
    )

    gm2 = default_gm2()
    gm2.propose(pts, vp, 0, per_type=50)
    t_gm2 = _best_of(lambda: gm2.propose(pts, vp, 0, per_type=50), 3)
    print(
        f"GM2 proposal, {len(gm2.models)} view models ({len(gm2.prototypes)} contact "
        f"prototypes) x 50 kept grasps per type: {t_gm2:.2f} s (goal <= 5 s); "
        f"{t_gm2 / t_prop:.2f}x GM1's 10 x 10 proposal"
    )
    import tempfile
    from pathlib import Path

    k1 = sum(len(c) for m in gm1.models for c in m.contacts)
    with tempfile.TemporaryDirectory() as d:
        b1 = gm1.save(Path(d) / "gm1.npz").stat().st_size
        b2 = gm2.save(Path(d) / "gm2.npz").stat().st_size
    print(
        f"model size: GM2 {gm2.n_kernels} contact kernels, {b2 / 1e6:.2f} MB; GM1 {k1} "
        f"kernels, {b1 / 1e6:.2f} MB (GM2 / GM1 = {gm2.n_kernels / k1:.2f} kernels, "
        f"{b2 / b1:.2f} bytes; goal < 1)"
    )


if __name__ == "__main__":
    main()
