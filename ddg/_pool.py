"""Stopping a ``ProcessPoolExecutor`` now, for the long jobs that Ctrl-C must end at once."""

from __future__ import annotations

from collections.abc import Iterable


def stop_pool(ex, pending: Iterable = ()) -> None:
    """Cancel what is queued and end the workers now (``shutdown`` alone waits for them).

    Used by ``ddg generate`` and ``ddg eval-gea`` when a run is interrupted or fails: what the
    workers had finished is already on disk, what they were doing is lost and redone on resume.
    """
    for f in pending:
        f.cancel()
    # Python 3.14 has terminate_workers(); before it the executor's processes are private.
    procs = list((getattr(ex, "_processes", None) or {}).values())
    queue = getattr(ex, "_result_queue", None)  # shutdown() drops the executor's reference
    ex.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        p.terminate()
    for p in procs:
        p.join(timeout=2.0)
        if p.is_alive():
            p.kill()
            p.join(timeout=2.0)
    # A worker stopped while it was sending a result leaves the executor's manager thread
    # reading the rest of that message forever, and the interpreter joins that thread at exit
    # (a Ctrl-C'd ``ddg generate`` under load then hung after its last line). With the workers
    # gone, closing this process's own end of the result pipe ends that read (end of file): the
    # thread takes the pool as broken and stops.
    if queue is not None:
        queue._writer.close()
