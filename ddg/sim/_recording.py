"""A trial's recording for replay: hand, object and hand–object contacts at ~33 Hz.

Contacts are ragged (a frame has any number of them), stored flat with per-frame offsets:
frame ``i`` owns rows ``contact_offsets[i]:contact_offsets[i + 1]`` of the ``contact_*`` arrays.
Everything is float32 (int for indices) so a recording is a few tens of kB.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from ddg.errors import DatasetError
from ddg.geometry import quat_slerp

__all__ = ["RecordingBuilder", "TrialRecording"]


@dataclass(frozen=True)
class TrialRecording:
    """Recorded frames of one trial (F frames, C contacts in all, D hand joints).

    Attributes:
        time: (F,) float32 simulated time, s.
        phase: (F,) int8 phase index (0 approach, 1 close, 2 lift, 3 hold; see ``PHASES``).
        wrist: (F, 7) float32 wrist pose in the world, position m + wxyz quaternion.
        joints: (F, D) float32 joint angles, rad, in the hand's waypoint order.
        object_pose: (F, 7) float32 object frame pose in the world, position m + wxyz quaternion.
        contact_offsets: (F+1,) int32; frame i's contacts are rows offsets[i]:offsets[i+1].
        contact_pos: (C, 3) float32 contact points in the world, m.
        contact_normal: (C, 3) float32 unit normals, pointing from the hand into the object.
        contact_force: (C,) float32 normal force magnitude, N.
        contact_link: (C,) int16 index into ``Hand.links`` of the touching hand link.
    """

    time: np.ndarray
    phase: np.ndarray
    wrist: np.ndarray
    joints: np.ndarray
    object_pose: np.ndarray
    contact_offsets: np.ndarray
    contact_pos: np.ndarray
    contact_normal: np.ndarray
    contact_force: np.ndarray
    contact_link: np.ndarray

    @property
    def n_frames(self) -> int:
        return len(self.time)

    def to_arrays(self) -> dict[str, np.ndarray]:
        """The recording as a flat dict of numpy arrays (the field names), for a dataset store."""
        return {f.name: getattr(self, f.name) for f in fields(self)}

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray]) -> TrialRecording:
        """Inverse of :meth:`to_arrays`; a missing array or inconsistent lengths → DatasetError."""
        names = [f.name for f in fields(cls)]
        missing = [n for n in names if n not in arrays]
        if missing:
            raise DatasetError(
                f"trial recording arrays lack {', '.join(missing)}; expected {', '.join(names)}"
            )
        rec = cls(**{n: np.asarray(arrays[n]) for n in names})
        f, c = rec.n_frames, len(rec.contact_pos)
        ok = (
            rec.phase.shape == (f,)
            and rec.wrist.shape == (f, 7)
            and rec.joints.ndim == 2
            and len(rec.joints) == f
            and rec.object_pose.shape == (f, 7)
            and rec.contact_offsets.shape == (f + 1,)
            and int(rec.contact_offsets[-1]) == c
            and rec.contact_normal.shape == (c, 3)
            and rec.contact_force.shape == (c,)
            and rec.contact_link.shape == (c,)
        )
        if not ok:
            shapes = {n: np.shape(arrays[n]) for n in names}
            raise DatasetError(
                f"trial recording arrays have inconsistent shapes {shapes}; expected F frames: "
                "time/phase (F,), wrist/object_pose (F, 7), joints (F, D), contact_offsets "
                "(F+1,) ending at C, contact_pos/normal (C, 3), contact_force/link (C,)"
            )
        return rec

    def contacts(self, frame: int) -> dict[str, np.ndarray]:
        """The contacts of one frame: pos (k, 3), normal (k, 3), force (k,), link (k,)."""
        if not -self.n_frames <= frame < self.n_frames:
            raise IndexError(f"frame {frame} out of range for {self.n_frames} frames")
        frame %= self.n_frames
        a, b = int(self.contact_offsets[frame]), int(self.contact_offsets[frame + 1])
        return {
            "pos": self.contact_pos[a:b],
            "normal": self.contact_normal[a:b],
            "force": self.contact_force[a:b],
            "link": self.contact_link[a:b],
        }

    def frame_at(self, t: float) -> int:
        """Index of the last frame at or before time t (s), clamped to the recording."""
        return int(np.clip(np.searchsorted(self.time, t, side="right") - 1, 0, self.n_frames - 1))

    def pose_at(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Interpolated state at time t (s): wrist (7,), joints (D,), object pose (7,), float64.

        Positions and joints are linear, quaternions slerped between the neighbouring frames;
        times outside the recording are clamped to its ends.
        """
        if self.n_frames == 0:
            raise IndexError("the recording has no frames")
        i = self.frame_at(t)
        j = min(i + 1, self.n_frames - 1)
        t0, t1 = float(self.time[i]), float(self.time[j])
        u = 0.0 if t1 <= t0 else float(np.clip((t - t0) / (t1 - t0), 0.0, 1.0))

        def pose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
            a, b = a.astype(np.float64), b.astype(np.float64)
            return np.concatenate([a[:3] + u * (b[:3] - a[:3]), quat_slerp(a[3:], b[3:], u)])

        q = self.joints[i].astype(np.float64)
        q = q + u * (self.joints[j].astype(np.float64) - q)
        return pose(self.wrist[i], self.wrist[j]), q, pose(self.object_pose[i], self.object_pose[j])


class RecordingBuilder:
    """Accumulates frames during a trial; :meth:`build` freezes them into a TrialRecording."""

    def __init__(self) -> None:
        self._time: list[float] = []
        self._phase: list[int] = []
        self._wrist: list[np.ndarray] = []
        self._joints: list[np.ndarray] = []
        self._object: list[np.ndarray] = []
        self._offsets: list[int] = [0]
        self._pos: list[np.ndarray] = []
        self._normal: list[np.ndarray] = []
        self._force: list[np.ndarray] = []
        self._link: list[np.ndarray] = []

    def add(
        self,
        time: float,
        phase: int,
        wrist: np.ndarray,
        joints: np.ndarray,
        object_pose: np.ndarray,
        contacts: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    ) -> None:
        """Append one frame; ``contacts`` is (pos (k, 3), normal (k, 3), force (k,), link (k,)).

        A frame at the time of the previous one is skipped (the final frame of a trial that
        ended on a recording tick)."""
        if self._time and self._time[-1] == time:
            return
        self._time.append(time)
        self._phase.append(phase)
        self._wrist.append(wrist)
        self._joints.append(joints)
        self._object.append(object_pose)
        pos, normal, force, link = contacts
        self._offsets.append(self._offsets[-1] + len(force))
        if len(force):
            self._pos.append(pos)
            self._normal.append(normal)
            self._force.append(force)
            self._link.append(link)

    def build(self, n_joints: int) -> TrialRecording:
        def stack(rows: list[np.ndarray], width: int) -> np.ndarray:
            return (
                np.concatenate(rows).astype(np.float32)
                if rows
                else np.zeros((0, width), np.float32)
            )

        def flat(rows: list[np.ndarray], dtype) -> np.ndarray:
            return np.concatenate(rows).astype(dtype) if rows else np.zeros(0, dtype)

        return TrialRecording(
            time=np.asarray(self._time, np.float32),
            phase=np.asarray(self._phase, np.int8),
            wrist=np.asarray(self._wrist, np.float32).reshape(-1, 7),
            joints=np.asarray(self._joints, np.float32).reshape(-1, n_joints),
            object_pose=np.asarray(self._object, np.float32).reshape(-1, 7),
            contact_offsets=np.asarray(self._offsets, np.int32),
            contact_pos=stack(self._pos, 3),
            contact_normal=stack(self._normal, 3),
            contact_force=flat(self._force, np.float32),
            contact_link=flat(self._link, np.int16),
        )
