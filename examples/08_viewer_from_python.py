"""08 — Start the viewer from Python on a chosen scene and layout.

Starts ``ddg_viz.App`` (what ``ddg-viz`` runs) on the bundled demo store with the shipped EM
evaluator, bound to loopback, with a viewer layout from ``layouts/`` (browse, compare-ranking,
debug-failure, tune). Every page that connects opens the chosen scene (``App(scene=...)``; a
reloaded page resumes where it was).
It prints the URL and serves until Ctrl-C, or for ``--serve-seconds``.

Run: ``.venv/bin/python examples/08_viewer_from_python.py [--scene can_017-0] [--layout tune]``
"""

from __future__ import annotations

import time
from pathlib import Path

import tyro

from ddg.em import SHIPPED_DIR
from ddg_viz import App

DEMO_STORE = Path(__file__).resolve().parents[1] / "data" / "demo"
"""The bundled demo store (README: ``data/demo``)."""


def main(
    scene: str = "can_017-0",
    layout: str = "compare-ranking",
    port: int = 8080,
    serve_seconds: float | None = None,
    em: bool = True,
    data: Path = DEMO_STORE,
) -> None:
    """Serve the viewer at http://127.0.0.1:PORT with ``scene`` open in every new page.

    Args:
        scene: Scene id every new page opens (see `ddg query`).
        layout: Viewer layout: a name in layouts/ or a path to a .toml.
        port: Port to bind on 127.0.0.1 (the next free one when taken).
        serve_seconds: Stop after this many seconds (default: serve until Ctrl-C).
        em: Load the shipped EM checkpoints as rankers (--no-em: GM likelihood only).
        data: Store directory.
    """
    # an unknown scene is one DatasetError naming the store's scenes, before anything serves
    app = App(data, SHIPPED_DIR if em else None, layout, host="127.0.0.1", port=port, scene=scene)
    try:
        rankers = ", ".join(app.scorer_names())
        print(f"layout {app.layout.name!r}, scene {scene}, rankers: {rankers}")
        print(f"serving http://127.0.0.1:{app.server.get_port()}", flush=True)
        stop = None if serve_seconds is None else time.monotonic() + serve_seconds
        while stop is None or time.monotonic() < stop:
            time.sleep(0.1)
    except KeyboardInterrupt:
        pass
    finally:
        app.stop()
    print("stopped")


if __name__ == "__main__":
    tyro.cli(main)
