"""03 — Hand kinematics: load a hand, check waypoints, batched FK, posed meshes, a render.

It prints the fingertip positions of the open and the closed hand and writes a picture of both
(MuJoCo's offscreen renderer; set MUJOCO_GL=egl or osmesa on a headless machine).

Run: ``.venv/bin/python examples/03_hand_kinematics.py [--hand dlr2|shadow|PATH/spec.toml]
[--out PNG]``
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import tyro

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402

from ddg.hands import Hand, fk, hand_meshes, load_hand  # noqa: E402


def render_open_closed(hand: Hand, out: Path, size: int = 360) -> None:
    """Render the hand open (top row) and closed (bottom row) from three views into ``out``."""
    from PIL import Image

    spec = mujoco.MjSpec()
    spec.worldbody.add_light(pos=[0.5, -0.5, 0.8], dir=[-0.5, 0.5, -0.8], diffuse=[0.6] * 3)
    spec.worldbody.add_light(pos=[-0.5, 0.4, 0.6], dir=[0.5, -0.4, -0.6], diffuse=[0.4] * 3)
    spec.visual.headlight.ambient = [0.35, 0.35, 0.35]
    ids = hand.attach(spec).ids(model := spec.compile())
    data = mujoco.MjData(model)
    renderer = mujoco.Renderer(model, size, size)
    rows = []
    for q in (hand.open_config, hand.close_target(hand.open_config)):
        ids.set_state(data, hand.waypoint(q=q))
        mujoco.mj_forward(model, data)
        row = []
        for azimuth, elevation in ((200.0, -15.0), (90.0, -5.0), (160.0, -70.0)):
            cam = mujoco.MjvCamera()
            cam.lookat[:] = hand.finger_direction * 0.09 + hand.palm_normal * 0.02
            cam.distance, cam.azimuth, cam.elevation = 0.42, azimuth, elevation
            renderer.update_scene(data, cam)
            row.append(renderer.render())
        rows.append(np.concatenate(row, axis=1))
    out.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(np.concatenate(rows, axis=0)).save(out)


def main(hand: str = "dlr2", out: Path | None = Path("docs/hand_open_closed.png")) -> None:
    """Print FK figures for a hand and render it open and closed.

    Args:
        hand: a built-in hand name or the path to a hand spec .toml.
        out: the PNG to write (None: render nothing).
    """
    hand_name = hand
    hand = load_hand(hand_name)
    print(hand, "waypoint_dim =", hand.waypoint_dim)
    print("wrist frame: palm normal", hand.palm_normal, "fingers", hand.finger_direction,
          "thumb side", hand.thumb_direction)  # fmt: skip
    q_open = hand.open_config
    w = hand.validate_waypoints(np.stack([hand.waypoint(q=q_open),
                                          hand.waypoint(q=hand.close_target(q_open))]))  # fmt: skip
    T_world_link = fk(hand, w)  # (2, L, 4, 4)
    distal = [hand.links.index(v[-1]) for v in hand.finger_links.values()]
    for label, T in zip(("open", "closed"), T_world_link, strict=True):
        print(f"{label}: distal link origins (m) in the wrist frame")
        for finger, i in zip(hand.finger_links, distal, strict=True):
            print(f"  {finger:>8s} {np.round(T[i, :3, 3], 4)}")
    meshes = hand_meshes(hand, w)
    print("posed mesh extents (m):", [np.round(m.extents, 3).tolist() for m in meshes])
    if out is not None:
        render_open_closed(hand, out)
        print("wrote", out)


if __name__ == "__main__":
    tyro.cli(main)
