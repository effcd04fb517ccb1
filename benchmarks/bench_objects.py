"""Time generation and convex decomposition of the 294-object library.

Usage: ``python benchmarks/bench_objects.py [--root DIR] [--workers K] [--per-class N]``.
Prints per-class generation time and face counts, then builds the library (or the first N objects
of each class) with a fresh convex-part cache under ``--root`` and reports the wall time per
object, with the ratio against a baseline measured in the same run: one plain convex hull of the
same meshes (the cheapest possible "decomposition").
"""

from __future__ import annotations

import argparse
import tempfile
import time
from collections import defaultdict
from pathlib import Path

from ddg.objects import CLASSES, ObjectLibrary, library_specs, make_object


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--root", type=Path, default=None, help="library dir (default: a temp dir)")
    ap.add_argument("--workers", type=int, default=2, help="worker processes for the build")
    ap.add_argument("--per-class", type=int, default=None, help="build only N objects per class")
    args = ap.parse_args()
    root = args.root or Path(tempfile.mkdtemp()) / "lib"
    specs = library_specs()
    if args.per_class is not None:
        specs = [s for s in specs if s.index < args.per_class]
    gen_t, faces, hull_t = defaultdict(list), defaultdict(list), 0.0
    for s in specs:
        t0 = time.perf_counter()
        obj = make_object(s)
        gen_t[s.cls].append(time.perf_counter() - t0)
        faces[s.cls].append(len(obj.mesh.faces))
        t0 = time.perf_counter()
        obj.mesh.convex_hull  # noqa: B018 (the baseline's work)
        hull_t += time.perf_counter() - t0
    print(f"{'class':9s} {'n':>3s} {'gen ms':>7s} {'faces min-max':>14s}")
    for c in CLASSES:
        if gen_t[c]:
            ms = 1000 * sum(gen_t[c]) / len(gen_t[c])
            print(f"{c:9s} {len(gen_t[c]):3d} {ms:7.1f} {min(faces[c]):6d}-{max(faces[c]):<6d}")
    lib = ObjectLibrary(root, cache_dir=root / "cache")
    t0 = time.perf_counter()
    lib.build(ids=[s.object_id for s in specs], workers=args.workers)
    wall = time.perf_counter() - t0
    n = len(specs)
    per_obj = wall / n
    base = hull_t / n
    print(f"built {n} objects in {wall:.0f} s with {args.workers} workers ({per_obj:.2f} s/object)")
    print(f"baseline convex hull {1000 * base:.1f} ms/object; build = {per_obj / base:.0f}x it")
    parts = defaultdict(list)
    for s in specs:
        parts[s.cls].append(lib.info(s.object_id)["n_parts"])
    for c in CLASSES:
        if parts[c]:
            print(f"{c:9s} parts {min(parts[c])}-{max(parts[c])}")


if __name__ == "__main__":
    main()
