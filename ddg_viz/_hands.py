"""Hand drawing: a posable rig (one frame per link, meshes sent once) and posed candidate meshes."""

from __future__ import annotations

from functools import cache

import numpy as np

from ddg.geometry import matrix_to_quat
from ddg.hands import Hand, fk, hand_meshes, link_meshes, load_hand
from ddg_viz._render import NO_SHADOWS


@cache
def hand(name: str) -> Hand:
    return load_hand(name)


@cache
def _links(name: str) -> dict:
    return link_meshes(hand(name))


class HandRig:
    """A hand in a scene whose pose updates only move link frames (no mesh resend).

    ``opacity`` (0–1, None opaque) makes the hand see-through, so what it hides (contacts, the
    object) stays visible; :meth:`set_opacity` changes it later without resending meshes.
    """

    def __init__(
        self,
        scene_api,
        root: str,
        hand_name: str,
        color=(200, 170, 140),
        opacity: float | None = None,
    ) -> None:
        self.hand = hand(hand_name)
        self.root = root
        self.gui_frames = []
        self.meshes = []
        self.visible = True
        self.opacity = opacity
        for link, mesh in _links(hand_name).items():
            frame = scene_api.add_frame(f"{root}/{link}", show_axes=False)
            if len(mesh.vertices):
                self.meshes.append(
                    scene_api.add_mesh_simple(
                        f"{root}/{link}/mesh",
                        mesh.vertices,
                        mesh.faces,
                        color=color,
                        opacity=_opacity(opacity),
                        **NO_SHADOWS,
                    )
                )
            self.gui_frames.append(frame)

    def pose(self, waypoint: np.ndarray) -> None:
        """Place the links for one waypoint (7 + D,) (m, wxyz, rad)."""
        T = fk(self.hand, np.asarray(waypoint, np.float64))
        q = matrix_to_quat(T[:, :3, :3])
        for frame, Ti, qi in zip(self.gui_frames, T, q, strict=True):
            frame.position = Ti[:3, 3]
            frame.wxyz = qi

    def set_visible(self, visible: bool) -> None:
        self.visible = bool(visible)
        for f in self.gui_frames:
            f.visible = self.visible

    def set_opacity(self, opacity: float | None) -> None:
        """0 (invisible) … 1 (opaque); None is opaque too."""
        self.opacity = opacity
        value = _opacity(opacity)
        for m in self.meshes:
            m.opacity = value

    def remove(self) -> None:
        for f in self.gui_frames:
            f.remove()
        self.gui_frames, self.meshes = [], []


def _opacity(opacity: float | None) -> float | None:
    """An opacity for viser: None (opaque) for None or ≥ 1, else clipped to [0, 1]."""
    if opacity is None or opacity >= 1.0:
        return None
    return float(np.clip(opacity, 0.0, 1.0))


def posed_meshes(hand_name: str, waypoints: np.ndarray) -> list:
    """World-frame merged meshes, one per waypoint row (N, 7 + D)."""
    return hand_meshes(hand(hand_name), np.asarray(waypoints, np.float64))
