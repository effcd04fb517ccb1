"""Hand drawing: a posable rig (one frame per link, meshes sent once) and posed candidate meshes."""

from __future__ import annotations

from functools import cache

import numpy as np

from ddg.geometry import matrix_to_quat
from ddg.hands import Hand, fk, hand_meshes, link_meshes, load_hand


@cache
def hand(name: str) -> Hand:
    return load_hand(name)


@cache
def _links(name: str) -> dict:
    return link_meshes(hand(name))


class HandRig:
    """A hand in a scene whose pose updates only move link frames (no mesh resend)."""

    def __init__(self, scene_api, root: str, hand_name: str, color=(200, 170, 140)) -> None:
        self.hand = hand(hand_name)
        self.root = root
        self.gui_frames = []
        for link, mesh in _links(hand_name).items():
            frame = scene_api.add_frame(f"{root}/{link}", show_axes=False)
            if len(mesh.vertices):
                scene_api.add_mesh_simple(
                    f"{root}/{link}/mesh", mesh.vertices, mesh.faces, color=color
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
        for f in self.gui_frames:
            f.visible = visible


def posed_meshes(hand_name: str, waypoints: np.ndarray) -> list:
    """World-frame merged meshes, one per waypoint row (N, 7 + D)."""
    return hand_meshes(hand(hand_name), np.asarray(waypoints, np.float64))
