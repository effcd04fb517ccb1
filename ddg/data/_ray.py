"""Generation on a Ray cluster: each scene is one task; results stream back to the single writer.

``address="local"`` starts a private local Ray with 2 CPUs (what CI tests); any other value is
passed to ``ray.init(address=...)`` (e.g. ``"auto"`` or ``"ray://head:10001"``).
"""

from __future__ import annotations

from ddg.errors import ConfigError

__all__ = ["ray_results"]


def _scene_task(scene_id, config):
    from ddg.data._generate import generate_scene

    return scene_id, generate_scene(scene_id, config)


def ray_results(todo, config, address: str):
    """Yield ``(scene_id, SceneData)`` as the Ray tasks finish."""
    try:
        import ray
    except ImportError:
        raise ConfigError("--ray needs the cluster extra: pip install 'ddg[cluster]'") from None
    started = False
    if not ray.is_initialized():
        if address == "local":
            ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
        else:
            ray.init(address=address, include_dashboard=False, log_to_driver=False)
        started = True
    try:
        task = ray.remote(_scene_task)
        pending = [task.remote(s, config) for s in todo]
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            yield ray.get(ready[0])
    finally:
        if started:
            ray.shutdown()
