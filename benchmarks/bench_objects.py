"""Time generation and convex decomposition of the 294-object library.

Usage: ``python benchmarks/bench_objects.py [root] [workers]``; prints per-class generation time
and face counts, then builds the library (fresh cache under ``root``) and reports the wall time.
"""

from __future__ import annotations

import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

from ddg.objects import CLASSES, ObjectLibrary, library_specs, make_object


def main() -> None:
    root = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp()) / "lib"
    workers = int(sys.argv[2]) if len(sys.argv) > 2 else 2
    gen_t, faces = defaultdict(list), defaultdict(list)
    for s in library_specs():
        t0 = time.perf_counter()
        obj = make_object(s)
        gen_t[s.cls].append(time.perf_counter() - t0)
        faces[s.cls].append(len(obj.mesh.faces))
    print(f"{'class':9s} {'n':>3s} {'gen ms':>7s} {'faces min-max':>14s}")
    for c in CLASSES:
        ms = 1000 * sum(gen_t[c]) / len(gen_t[c])
        print(f"{c:9s} {len(gen_t[c]):3d} {ms:7.1f} {min(faces[c]):6d}-{max(faces[c]):<6d}")
    lib = ObjectLibrary(root, cache_dir=root / "cache")
    t0 = time.perf_counter()
    lib.build(workers=workers)
    wall = time.perf_counter() - t0
    per_class = defaultdict(list)
    for s in library_specs():
        per_class[s.cls].append(lib.info(s.object_id)["n_parts"])
    print(f"built 294 objects in {wall:.0f} s with {workers} workers ({wall / 294:.2f} s/object)")
    for c in CLASSES:
        print(f"{c:9s} parts {min(per_class[c])}-{max(per_class[c])}")


if __name__ == "__main__":
    main()
