"""Fixtures the viewer tests share: an untrained EM checkpoint, the tiny generated store, and an
app on it and on the bundled demo store. The helpers they use live in ``test_viz_session``,
where the other viewer tests import them from."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def em_dir(tmp_path_factory):
    """A folder holding one untrained EM1 lite checkpoint for the DLR hand, ``em1_lite``."""
    from test_viz_session import save_lite_checkpoint

    folder = tmp_path_factory.mktemp("em")
    save_lite_checkpoint(folder)
    return folder


@pytest.fixture(scope="session")
def demo_store(tmp_path_factory):
    """A tiny generated store: 2 scenes of 8 grasps and 2 views each."""
    from ddg_viz._demo_store import build_demo_store

    root = tmp_path_factory.mktemp("viz") / "store"
    build_demo_store(root, n_scenes=2, n_grasps=8, n_views=2)
    return root


@pytest.fixture(scope="module")
def tiny_app(demo_store, em_dir):
    """The app on the tiny store, with the ``em1_lite`` checkpoint."""
    from test_viz_session import free_port

    from ddg_viz import App

    a = App(demo_store, em_dir, "browse", port=free_port())
    yield a
    a.stop()


@pytest.fixture(scope="module")
def bundled_app(em_dir):
    """The app on the bundled demo store (real GM1 grasps, simulated outcomes, recordings)."""
    from test_viz_session import demo_data_or_skip, free_port

    from ddg_viz import App
    from ddg_viz._defaults import DEMO_DATA

    demo_data_or_skip()
    a = App(DEMO_DATA, em_dir, "browse", port=free_port())
    yield a
    a.stop()


@pytest.fixture(scope="module")
def shipped_app():
    """The app on the bundled demo store with the shipped EMs (EM-G, EM1 lite, their mean)."""
    from test_viz_session import demo_data_or_skip, free_port

    from ddg_viz import App
    from ddg_viz._defaults import DEMO_DATA

    demo_data_or_skip()
    a = App(DEMO_DATA, "ddg/em/checkpoints", "browse", port=free_port())
    yield a
    a.stop()
