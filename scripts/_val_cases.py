"""The resumable case runner of the validation studies (``gm2_budget.py``, ``trial_details.py``).

Each study runs one function per val scene in worker processes and appends its result, a dict
with a ``"scene"`` key (``"skipped"`` when the scene gave no case), as one line of
``OUT/cases.jsonl``; a re-run reads that file first and runs only what it still needs. A later
line for a scene replaces an earlier one.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path


def load_cases(sink: Path) -> dict[str, dict]:
    """Scene → its latest result in ``sink`` (empty when the file does not exist)."""
    done: dict[str, dict] = {}
    if sink.is_file():
        for line in sink.read_text().splitlines():
            r = json.loads(line)
            done[r["scene"]] = r
    return done


def n_cases(done: dict[str, dict]) -> int:
    """Results that are cases (the scene was not skipped)."""
    return sum("skipped" not in r for r in done.values())


def first_cases(done: dict[str, dict], scenes: list[str], n: int) -> list[dict]:
    """The first ``n`` results that are cases, in ``scenes`` order: the same cases for every
    setting a study compares."""
    return [done[s] for s in scenes if s in done and "skipped" not in done[s]][:n]


def paired(base: list[bool], other: list[bool]) -> str:
    """``other`` against ``base`` on the same cases: McNemar's exact p and the discordant
    counts, as ``"0.230 (9 lost, 16 won)"``."""
    from ddg.eval._gea_stats import mcnemar_p

    lost = sum(x and not y for x, y in zip(base, other, strict=True))
    won = sum(y and not x for x, y in zip(base, other, strict=True))
    return f"{mcnemar_p(lost, won):.3f} ({lost} lost, {won} won)"


def _init() -> None:
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)


def run_cases(
    sink: Path,
    done: dict[str, dict],
    todo: list[tuple[str, tuple]],
    fn: Callable[..., dict],
    workers: int,
    wanted: Callable[[str], bool],
) -> None:
    """Run ``fn(scene, *args)`` for the ``(scene, args)`` of ``todo`` in order on ``workers``
    processes, while ``wanted(scene)`` says the next one is still needed; each result goes to
    ``done`` and is appended to ``sink`` as it arrives (Ctrl-C keeps what has finished)."""
    import multiprocessing as mp
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    todo = list(todo)

    def more() -> bool:
        return bool(todo) and wanted(todo[0][0])

    if not more():
        return
    sink.parent.mkdir(parents=True, exist_ok=True)
    ex = ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn"), initializer=_init)
    inflight = set()
    with open(sink, "a") as f:
        try:
            while more() or inflight:
                while more() and len(inflight) < 2 * workers:
                    scene, args = todo.pop(0)
                    inflight.add(ex.submit(fn, scene, *args))
                fin, inflight = wait(inflight, return_when=FIRST_COMPLETED)
                for fut in fin:
                    r = fut.result()
                    done[r["scene"]] = r
                    f.write(json.dumps(r) + "\n")
                    f.flush()
                    print(f"  {n_cases(done)} cases", flush=True)
        finally:
            ex.shutdown(wait=False, cancel_futures=True)
