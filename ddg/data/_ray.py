"""Generation on a Ray cluster: each scene is one task; results stream back to the single writer.

``address="local"`` starts a private local Ray with 2 CPUs (what CI tests); any other value is
passed to ``ray.init(address=...)``: ``"auto"`` on a node of a cluster started with
``ray start``, or ``"HEAD_IP:6379"`` (the head's GCS address). ``docs/cluster.md`` is the recipe.

Why a dead worker loses and duplicates nothing:

- Workers only compute. A task returns its scene's ``SceneData`` to the driver; only the driver
  (the process running ``ddg generate``) writes the store, one committed scene at a time, so
  workers need no access to it and a half-finished task leaves nothing behind.
- A task whose worker process or node dies is re-run by Ray, up to :data:`MAX_RETRIES` times
  (wherever there is a free CPU); its result reaches the driver once, from whichever attempt
  finished. An exception raised by the scene's own code is not retried: it would raise again.
- A task that fails for good is yielded as a :class:`~ddg.data._generate.SceneFailure` with
  the reason, so ``generate`` reports it (``summary["failed"]``) and goes on with the other
  scenes; the scene is neither written nor marked left out, so re-running the same command
  retries exactly the failed and the unfinished scenes.
- At most ``2 × the cluster's CPUs`` tasks are in flight (re-read as nodes join or leave), so
  neither the driver nor the object store holds more than a window of finished scenes.
"""

from __future__ import annotations

import itertools

from ddg.errors import ConfigError

__all__ = ["MAX_RETRIES", "ray_results"]

MAX_RETRIES = 3
"""Re-runs of a scene task whose worker process or node died (Ray's system failures only)."""


def _scene_task(scene_id, config, driver_version: str):
    import ddg
    from ddg.data._generate import generate_scene

    if ddg.__version__ != driver_version:
        raise ConfigError(
            f"this Ray worker runs ddg {ddg.__version__} but the driver runs {driver_version}; "
            "install the same ddg on every node"
        )
    return scene_id, generate_scene(scene_id, config)


def _window(ray) -> int:
    return max(2, 2 * int(ray.cluster_resources().get("CPU", 1)))


def _reason(ray, exc: Exception) -> str:
    """One line saying why a task failed for good."""
    if isinstance(exc, ray.exceptions.RayTaskError) and exc.cause is not None:
        return f"{type(exc.cause).__name__}: {exc.cause}"
    first = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
    return f"{type(exc).__name__} after {MAX_RETRIES} retries: {first}"


def _connect(ray, address: str) -> bool:
    """Connect this process to Ray; returns whether it did (so it disconnects afterwards)."""
    if ray.is_initialized():
        return False
    try:
        if address == "local":
            ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
        else:
            ray.init(address=address, include_dashboard=False, log_to_driver=False)
    except ConnectionError as e:
        raise ConfigError(
            f"cannot reach a Ray cluster at --ray {address!r} ({e}); start one with "
            "`ray start --head` and pass its address (HEAD_IP:6379), or 'auto' on one of its "
            "nodes, or 'local' for a private one"
        ) from None
    return True


def ray_results(todo, config, address: str):
    """Yield ``(scene_id, SceneData | SceneFailure)`` as the Ray tasks finish.

    Closing the generator early (Ctrl-C in the driver) cancels the tasks in flight.
    """
    try:
        import ray
    except ImportError:
        raise ConfigError("--ray needs the cluster extra: pip install 'ddg[cluster]'") from None
    import ddg
    from ddg.data._generate import SceneFailure

    started = _connect(ray, address)
    task = ray.remote(max_retries=MAX_RETRIES, retry_exceptions=False)(_scene_task)
    scenes = iter(todo)
    pending: dict = {}  # ObjectRef → scene id
    finished = False
    try:
        while True:
            for s in itertools.islice(scenes, max(0, _window(ray) - len(pending))):
                pending[task.remote(s, config, ddg.__version__)] = s
            if not pending:
                break
            (ref,), _ = ray.wait(list(pending), num_returns=1)
            scene_id = pending.pop(ref)
            try:
                out = ray.get(ref)
            except ray.exceptions.RayError as e:
                out = scene_id, SceneFailure(_reason(ray, e))
            del ref  # the object store may free the result once the driver has it
            yield out
            del out
        finished = True
    finally:
        if not finished:
            for ref in pending:
                ray.cancel(ref, force=True)
        if started:
            ray.shutdown()
