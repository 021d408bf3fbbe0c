"""Episode recordings: one episode as a rerun `.rrd` (point cloud, hand poses and trajectories, joint velocities,
reward, on the `step` and `time` timelines) and as an MCAP file in Foxglove schemas (`/points`, `/tf`,
`/joint_velocity`, `/reward`). Frames are buffered and both files are written by `save`, each to `<name>.tmp`
renamed when complete, so a killed run never leaves a complete-looking recording.
"""

from __future__ import annotations

import json
import os
import uuid
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from decoup.artifacts import tmp_path
from decoup.viz.mcap_io import (
    _TIME,
    FRAME_TRANSFORM_SCHEMA,
    POINTCLOUD_SCHEMA,
    _time,
    _transform,
    pointcloud_message,
)

Pose = tuple[np.ndarray, np.ndarray]  # position [3], quaternion wxyz [4], world frame

# Classes of the masked cloud; a later mask wins, so a handle point (also in the drawer mask) shows as handle.
MASK_CLASSES = [(1, "drawer", (60, 120, 230)), (2, "robot", (150, 150, 150)), (3, "handle", (230, 60, 40))]
MASK_COLUMN = {"handle": 0, "drawer": 1, "robot": 2}  # column of Frame.points' masks
AXIS_LENGTH = 0.1  # m
REWARD_SCHEMA = {"title": "decoup.Reward", "type": "object",
                 "properties": {"timestamp": _TIME, "step": {"type": "integer"}, "reward": {"type": "number"},
                                "success": {"type": "boolean"}}}


@dataclass
class Frame:
    step: int                       # control step index t
    time_s: float                   # t * dt
    hand: Pose                      # the acting end effector: robot hand (robot variants) or floating gripper (ee)
    gripper: Pose | None            # the floating gripper's hand (robot variants; None for ee)
    reward: float
    success: bool
    joint_vel: np.ndarray | None    # [11] base (4) + arm (7) joint velocities, robot variants only
    points: tuple[np.ndarray, np.ndarray, np.ndarray] | None  # xyz [N,3], rgb [N,3] in [0,1], masks [N,3] bool


class EpisodeRecording:
    """Collects the frames of one episode; `save` writes `<stem>.rrd` and `<stem>.mcap`."""

    def __init__(self, stem: Path, meta: dict, joint_names: list[str] | None = None):
        self.stem, self.meta, self.joint_names = Path(stem), dict(meta), joint_names
        self.frames: list[Frame] = []

    def add(self, frame: Frame) -> None:
        if frame.joint_vel is not None:
            if self.joint_names is None:
                self.joint_names = [f"joint{i}" for i in range(len(frame.joint_vel))]
            if len(frame.joint_vel) != len(self.joint_names):
                raise ValueError(f"{len(frame.joint_vel)} joint velocities for {len(self.joint_names)} joint names")
        self.frames.append(frame)

    def save(self) -> tuple[Path, Path]:
        self.stem.parent.mkdir(parents=True, exist_ok=True)
        rrd, mcap = Path(f"{self.stem}.rrd"), Path(f"{self.stem}.mcap")
        _atomic_write(rrd, self._write_rrd)
        _atomic_write(mcap, self._write_mcap)
        return rrd, mcap

    # ---- rerun -----------------------------------------------------------------------------------------
    def _write_rrd(self, path: Path) -> None:
        import rerun as rr

        # A dedicated stream: never the process-global one, which other code (or a notebook) may own. A fresh id,
        # because the viewer merges recordings that share one.
        rec = rr.RecordingStream(application_id="decoup", recording_id=uuid.uuid4().hex)
        rec.save(path)
        rec.set_log_time_enabled(False)  # wall-clock time of logging means nothing here: only step and time
        rec.send_recording_name(self.stem.name)
        rec.log("meta", rr.TextDocument(_markdown(self.meta), media_type="text/markdown"), static=True)
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)  # SAPIEN's world is z-up
        if any(f.points is not None for f in self.frames):
            rec.log("world/points_masked", rr.AnnotationContext(MASK_CLASSES), static=True)
        trails: dict[str, list[np.ndarray]] = {"hand": [], "gripper": []}
        for f in self.frames:
            rec.set_time("step", sequence=f.step)
            rec.set_time("time", duration=f.time_s)
            for name, pose in (("hand", f.hand), ("gripper", f.gripper)):
                if pose is not None:
                    trails[name].append(np.asarray(pose[0], dtype=np.float32))
                    _log_pose(rec, name, pose, trails[name])
            if f.points is not None:
                _log_points(rec, *f.points)
            if f.joint_vel is not None:
                for name, v in zip(self.joint_names, f.joint_vel):
                    rec.log(f"joints/{name}", rr.Scalars(float(v)))
            rec.log("reward", rr.Scalars(float(f.reward)))
            rec.log("success", rr.Scalars(float(f.success)))
        rec.flush()
        rec.disconnect()  # closes the file sink and writes the footer

    # ---- MCAP ------------------------------------------------------------------------------------------
    def _write_mcap(self, path: Path) -> None:
        from mcap.writer import Writer

        with open(path, "wb") as fh:
            w = Writer(fh)
            w.start(profile="", library="decoup")
            channels = _McapChannels(w)
            joint_schema = self._joint_schema() if self.joint_names else None
            for f in self.frames:
                t_ns = round(f.time_s * 1e9)
                if f.points is not None:
                    channels.add("/points", POINTCLOUD_SCHEMA, t_ns, pointcloud_message(t_ns, *f.points))
                for name, pose in (("hand", f.hand), ("gripper", f.gripper)):
                    if pose is not None:
                        channels.add("/tf", FRAME_TRANSFORM_SCHEMA, t_ns, _transform(t_ns, "world", name, *pose))
                if f.joint_vel is not None:
                    msg = {"timestamp": _time(t_ns), "step": f.step,
                           **{n: float(v) for n, v in zip(self.joint_names, f.joint_vel)}}
                    channels.add("/joint_velocity", joint_schema, t_ns, msg)
                channels.add("/reward", REWARD_SCHEMA, t_ns, {"timestamp": _time(t_ns), "step": f.step,
                                                              "reward": float(f.reward), "success": bool(f.success)})
            w.add_metadata("episode", {k: str(v) for k, v in self.meta.items()})
            w.finish()

    def _joint_schema(self) -> dict:
        return {"title": "decoup.JointVelocity", "type": "object",
                "properties": {"timestamp": _TIME, "step": {"type": "integer"},
                               **{n: {"type": "number"} for n in self.joint_names}}}



class _McapChannels:
    """Registers a topic's schema and channel on its first message, so a recording only holds topics it uses."""

    def __init__(self, writer):
        self.w, self.ids, self.seq = writer, {}, 0

    def add(self, topic: str, schema: dict, t_ns: int, msg: dict) -> None:
        if topic not in self.ids:
            sid = self.w.register_schema(schema["title"], "jsonschema", json.dumps(schema).encode())
            self.ids[topic] = self.w.register_channel(topic, "json", sid)
        self.w.add_message(self.ids[topic], log_time=t_ns, publish_time=t_ns, sequence=self.seq,
                           data=json.dumps(msg).encode())
        self.seq += 1


def _log_pose(rec, name: str, pose: Pose, trail: list[np.ndarray]) -> None:
    import rerun as rr

    p, q = np.asarray(pose[0], dtype=np.float32), np.asarray(pose[1], dtype=np.float32)
    rec.log(f"world/{name}", rr.Transform3D(translation=p, quaternion=rr.Quaternion(xyzw=q[[1, 2, 3, 0]])),
            rr.TransformAxes3D(AXIS_LENGTH))
    rec.log(f"world/{name}_trajectory", rr.LineStrips3D([np.stack(trail)], radii=0.002))


def _log_points(rec, xyz: np.ndarray, rgb: np.ndarray, masks: np.ndarray) -> None:
    import rerun as rr

    rec.log("world/points", rr.Points3D(xyz, colors=np.clip(rgb, 0.0, 1.0), radii=0.004))
    class_ids = np.zeros(len(xyz), dtype=np.uint16)
    for cid, name, _ in MASK_CLASSES:
        class_ids[masks[:, MASK_COLUMN[name]]] = cid
    rec.log("world/points_masked", rr.Points3D(xyz, class_ids=class_ids, radii=0.004))


def _markdown(meta: dict) -> str:
    return "\n".join(f"- **{k}**: {v}" for k, v in meta.items())


def _atomic_write(path: Path, write: Callable[[Path], None]) -> None:
    """write(tmp) then rename: the final name only ever holds a complete file; a failed write leaves nothing."""
    tmp = tmp_path(path)
    try:
        write(tmp)
        with open(tmp, "rb") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


# ---- readers -------------------------------------------------------------------------------------------
def mcap_summary(path: Path | str) -> dict[str, dict]:
    """{topic: {"schema": schema name, "messages": count}} from the MCAP summary section."""
    from mcap.reader import make_reader

    with open(path, "rb") as fh:
        summary = make_reader(fh).get_summary()
    counts = summary.statistics.channel_message_counts
    return {ch.topic: {"schema": summary.schemas[ch.schema_id].name, "messages": counts.get(cid, 0)}
            for cid, ch in summary.channels.items()}


def rrd_entities(path: Path | str) -> set[str]:
    """Entity paths of the first recording in an .rrd, as logged (no leading '/'), read by rerun's own reader."""
    from rerun.chunk import RrdReader

    return {e.lstrip("/") for e in RrdReader(path).store().schema().entity_paths()}
