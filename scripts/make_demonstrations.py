"""Re-create the ten demonstrations under ddg/gm/demos/data/ and their contact sheet.

Deterministic: each demonstration is a fixed training object in a seeded scene (friction 1.0,
the class's midpoint mass), grasped by its type's recipe and checked by one simulated trial,
whose outcome is printed and written into the demonstration's notes.

    .venv/bin/python scripts/make_demonstrations.py [--only rim,pinch] [--no-sheet]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

from ddg.gm._demonstration import GRASP_TYPES  # noqa: E402
from ddg.gm.demos import (  # noqa: E402
    build_demonstration,
    demonstration_path,
    load_demonstrations,
    render_contact_sheet,
)
from ddg.hands import load_hand  # noqa: E402

SHEET = Path(__file__).resolve().parents[1] / "docs" / "demonstrations.png"


def main() -> int:
    """Build, check, store; exit status 1 when any demonstration's trial is not a success."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", default="", help="comma-separated grasp types (default: all)")
    parser.add_argument("--no-sheet", action="store_true", help="skip docs/demonstrations.png")
    args = parser.parse_args()
    names = [n for n in args.only.split(",") if n] or list(GRASP_TYPES)
    failed = []
    for name in names:
        t0 = time.perf_counter()
        demo, outcome = build_demonstration(name)
        path = demo.save(demonstration_path(name))
        print(
            f"{name:14s} {demo.object_id:12s} {outcome:8s} {len(demo.cloud):6d} points "
            f"{len(demo.viewpoints)} views  {time.perf_counter() - t0:5.1f} s  -> {path.name}"
        )
        if outcome != "success":
            failed.append(name)
    if not args.no_sheet:
        sheet = render_contact_sheet(load_demonstrations(), load_hand("dlr2"), SHEET)
        print("contact sheet:", sheet)
    if failed:
        print("NOT successful:", ", ".join(failed), file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
