"""07 — Record a store scene to a rerun .rrd.

Writes one scene of the bundled demo store to a rerun recording with ``ddg.record.record_scene``
(what ``ddg record`` runs): the table, the object, the kept views' cameras, depth and clouds, the
top-ranked GM candidates (posed hands coloured by score), the ranking on the ``rank`` timeline
and each candidate's stored trial on ``sim_time``, with the blueprint of
``layouts/rerun_scene.toml`` stored in the file. It prints what was written and how to open it.

Run: ``.venv/bin/python examples/07_record_scene.py [--scene mug_021-0] [--top 5] [--em]``
"""

from __future__ import annotations

import os
from pathlib import Path

import tyro

os.environ.setdefault("RERUN_TELEMETRY_ENABLED", "false")

from ddg.data import Dataset  # noqa: E402
from ddg.em import shipped_checkpoint  # noqa: E402
from ddg.record import DEFAULT_LAYOUT, record_scene  # noqa: E402

DEMO_STORE = Path(__file__).resolve().parents[1] / "data" / "demo"
"""The bundled demo store (README: ``data/demo``)."""


def main(
    scene: str | None = None,
    out: Path | None = None,
    top: int = 10,
    em: bool = False,
    trials: bool = True,
    layout: Path = DEFAULT_LAYOUT,
    data: Path = DEMO_STORE,
) -> None:
    """Record one scene, its best ``top`` GM candidates and their stored trials to a .rrd.

    Args:
        scene: Scene id, e.g. mug_021-0 (default: the store's first scene).
        out: Output .rrd (default: out/examples/07_<scene>.rrd).
        top: Candidates to record, best ranked first (>= 1).
        em: Rank by the shipped EM evaluator instead of the stored GM rank.
        trials: Log each kept candidate's stored trial (--no-trials: candidates only).
        layout: Rerun blueprint layout file.
        data: Store directory.
    """
    with Dataset.open(data) as ds:
        if scene is None:
            scene = ds.scenes(columns=["scene_id"], limit=1).column("scene_id")[0].as_py()
        out = out or Path("out/examples") / f"07_{scene}.rrd"
        s = record_scene(
            out,
            ds,
            scene,
            grasps=f"top:{top}",
            em=shipped_checkpoint() if em else None,
            layout=layout,
            trials=trials,
        )
    print(
        f"scene {s.scene_id}: {s.n_candidates} candidates ranked by {s.ranker}, "
        f"{s.n_trials} trials, {s.n_views} views, blueprint {s.blueprint!r}"
    )
    print(f"wrote {s.path} ({s.bytes / 1e6:.2f} MB)")
    print(f"open it with: rerun {s.path}")


if __name__ == "__main__":
    tyro.cli(main)
