"""Render settings for a page that stays responsive in a browser without a GPU.

Headless chromium on this project's machines renders WebGL in software (SwiftShader), where a
frame of a scene with a hand costs 250–400 ms at 1440×900. Two of viser's defaults cost more
than the rest of the page together there (issue #14, measured with the probes described in
``benchmarks/bench_viz_browse.py``):

- the image-based lighting of its default environment map: the first lit mesh a page shows
  makes the browser prefilter the HDR map, 10–15 s before the page answers again, and every
  lit pixel samples it afterwards;
- dynamic shadows (meshes cast and receive them by default, and the default lights cast them):
  a shadow map per light re-rendered every frame while anything moves.

A grasp viewer gains nothing from either, so the page uses the default direct lights without
shadows and no environment map, and no node casts or receives a shadow.
"""

from __future__ import annotations

NO_SHADOWS = {"cast_shadow": False, "receive_shadow": False}
"""Keyword arguments for every ``add_mesh_simple`` / ``add_camera_frustum``."""


def configure_lights(scene_api) -> None:
    """The page's lights: viser's default direct lights, no shadow maps, no environment map."""
    scene_api.configure_default_lights(True, cast_shadow=False)
    scene_api.configure_environment_map(None)
