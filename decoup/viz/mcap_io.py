"""MCAP shards of robot frames, in schemas Foxglove renders: the fused point cloud as `foxglove.PointCloud`
(x, y, z float32, r, g, b, a uint8, three mask bytes), the robot's hand and the floating gripper's hand as
`foxglove.FrameTransform`, and the object state as a JSON-schema message whose fields are the named slices of
the state layout. JSON encoding throughout (bytes as base64), so any MCAP reader can decode it. Demonstration
shards (`collect.demos=true`) add `/action` per frame: the robot's 13-D normalized action applied after that
observation, the reward and terminated/truncated it earned, and the robot's state vector (imitation learning's
input); it is written just before the frame's `/object_state`, which closes a frame.

Writing goes to `<name>.<random>.tmp` (one per writer) and is renamed when the shard is finished: a shard file
without `.tmp` is complete. Its sha256 is recorded beside it (`<name>.sha256`, written before the rename) so that a
resumed collection can tell a finished shard from one damaged since (`intact`); the readers validate each chunk's
CRC, so a damaged shard that got past that is one error naming the file, never a decoder's traceback.
"""

from __future__ import annotations

import base64
import json
import os
import struct
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from decoup.artifacts import sha256_file, tmp_path, write_json_atomic
from decoup.errors import UserError

FLOAT32, UINT8 = 7, 1  # foxglove.NumericType
POINT_FIELDS = [("x", 0, FLOAT32), ("y", 4, FLOAT32), ("z", 8, FLOAT32), ("red", 12, UINT8), ("green", 13, UINT8),
                ("blue", 14, UINT8), ("alpha", 15, UINT8), ("mask_handle", 16, UINT8), ("mask_drawer", 17, UINT8),
                ("mask_robot", 18, UINT8)]
POINT_STRIDE = 19
POINT_DTYPE = np.dtype([("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("rgba", "u1", 4), ("mask", "u1", 3)])

_VEC3 = {"type": "object", "properties": {k: {"type": "number"} for k in "xyz"}}
_QUAT = {"type": "object", "properties": {k: {"type": "number"} for k in "xyzw"}}
_TIME = {"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}}
POINTCLOUD_SCHEMA = {
    "title": "foxglove.PointCloud", "type": "object",
    "properties": {
        "timestamp": _TIME, "frame_id": {"type": "string"},
        "pose": {"type": "object", "properties": {"position": _VEC3, "orientation": _QUAT}},
        "point_stride": {"type": "integer"},
        "fields": {"type": "array", "items": {"type": "object", "properties": {
            "name": {"type": "string"}, "offset": {"type": "integer"}, "type": {"type": "integer"}}}},
        "data": {"type": "string", "contentEncoding": "base64"},
    },
}
FRAME_TRANSFORM_SCHEMA = {
    "title": "foxglove.FrameTransform", "type": "object",
    "properties": {"timestamp": _TIME, "parent_frame_id": {"type": "string"}, "child_frame_id": {"type": "string"},
                   "translation": _VEC3, "rotation": _QUAT},
}


def state_schema(layout, fields: tuple[str, ...]) -> dict:
    sizes = dict(layout.fields)
    return {"title": f"decoup.ObjectState ({layout.version})", "type": "object",
            "properties": {"timestamp": _TIME, "episode": {"type": "integer"}, "step": {"type": "integer"},
                           **{f: {"type": "array", "items": {"type": "number"}, "minItems": sizes[f],
                                  "maxItems": sizes[f]} for f in fields}}}


def action_schema(robot_layout, act_dim: int) -> dict:
    nums = lambda n: {"type": "array", "items": {"type": "number"}, "minItems": n, "maxItems": n}  # noqa: E731
    return {"title": f"decoup.RobotAction ({robot_layout.version})", "type": "object",
            "properties": {"timestamp": _TIME, "episode": {"type": "integer"}, "step": {"type": "integer"},
                           "action": nums(act_dim), "reward": {"type": "number"}, "terminated": {"type": "boolean"},
                           "truncated": {"type": "boolean"}, "robot_state": nums(robot_layout.dim)}}


def _time(t_ns: int) -> dict:
    return {"sec": int(t_ns // 1_000_000_000), "nsec": int(t_ns % 1_000_000_000)}


def encode_points(xyz: np.ndarray, rgb: np.ndarray, mask: np.ndarray) -> bytes:
    pts = np.zeros(len(xyz), dtype=POINT_DTYPE)
    pts["x"], pts["y"], pts["z"] = xyz[:, 0], xyz[:, 1], xyz[:, 2]
    pts["rgba"][:, :3] = np.clip(rgb * 255.0 + 0.5, 0, 255).astype(np.uint8)
    pts["rgba"][:, 3] = 255
    pts["mask"] = mask.astype(np.uint8)
    return pts.tobytes()


def decode_points(data: bytes) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    pts = np.frombuffer(data, dtype=POINT_DTYPE)
    xyz = np.stack([pts["x"], pts["y"], pts["z"]], 1)
    return xyz, pts["rgba"][:, :3].astype(np.float32) / 255.0, pts["mask"].astype(bool)


def pointcloud_message(t_ns: int, xyz: np.ndarray, rgb: np.ndarray, mask: np.ndarray) -> dict:
    """A `foxglove.PointCloud` message of world-frame points (see POINT_FIELDS)."""
    return {
        "timestamp": _time(t_ns), "frame_id": "world",
        "pose": {"position": {"x": 0.0, "y": 0.0, "z": 0.0}, "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}},
        "point_stride": POINT_STRIDE, "fields": [dict(name=n, offset=o, type=t) for n, o, t in POINT_FIELDS],
        "data": base64.b64encode(encode_points(xyz, rgb, mask)).decode()}


def _transform(t_ns, parent, child, p, q_wxyz) -> dict:
    return {"timestamp": _time(t_ns), "parent_frame_id": parent, "child_frame_id": child,
            "translation": dict(zip("xyz", map(float, p))),
            "rotation": {"x": float(q_wxyz[1]), "y": float(q_wxyz[2]), "z": float(q_wxyz[3]), "w": float(q_wxyz[0])}}


class ShardWriter:
    """One MCAP shard: frames of whole episodes. Use as a context manager; it is complete only on clean exit."""

    def __init__(self, path: Path, layout, state_fields: tuple[str, ...], robot_layout=None, act_dim: int = 13):
        """robot_layout: record `/action` (demonstrations) with robot state vectors of that layout."""
        from mcap.writer import Writer

        self.path = Path(path)
        self.tmp = tmp_path(self.path)  # one per writer
        self.fields = state_fields
        self._f = open(self.tmp, "wb")
        self.w = Writer(self._f)
        self.w.start(profile="", library="decoup")
        js = lambda s: json.dumps(s).encode()  # noqa: E731
        pc = self.w.register_schema("foxglove.PointCloud", "jsonschema", js(POINTCLOUD_SCHEMA))
        tf = self.w.register_schema("foxglove.FrameTransform", "jsonschema", js(FRAME_TRANSFORM_SCHEMA))
        st = self.w.register_schema("decoup.ObjectState", "jsonschema", js(state_schema(layout, state_fields)))
        self.ch = dict(points=self.w.register_channel("/robot/points", "json", pc),
                       tf=self.w.register_channel("/tf", "json", tf),
                       state=self.w.register_channel("/object_state", "json", st))
        if robot_layout is not None:
            ac = self.w.register_schema("decoup.RobotAction", "jsonschema", js(action_schema(robot_layout, act_dim)))
            self.ch["action"] = self.w.register_channel("/action", "json", ac)
        self.frames = 0
        self.seq = 0

    def _add(self, channel: str, t_ns: int, msg: dict) -> None:
        self.w.add_message(self.ch[channel], log_time=t_ns, publish_time=t_ns, sequence=self.seq,
                           data=json.dumps(msg).encode())
        self.seq += 1

    def write_frame(self, t_ns: int, episode: int, step: int, xyz, rgb, mask, state: dict, robot_hand, gripper_hand,
                    action: dict | None = None):
        """robot_hand / gripper_hand: (position [3], quaternion wxyz [4]) in the world frame; action (demonstration
        shards): {action [13], reward, terminated, truncated, robot_state [robot layout dim]}."""
        self._add("points", t_ns, pointcloud_message(t_ns, xyz, rgb, mask))
        self._add("tf", t_ns, _transform(t_ns, "world", "robot_hand", *robot_hand))
        self._add("tf", t_ns, _transform(t_ns, "world", "floating_gripper", *gripper_hand))
        if action is not None:
            self._add("action", t_ns, {"timestamp": _time(t_ns), "episode": episode, "step": step,
                                       "action": [float(x) for x in np.ravel(action["action"])],
                                       "reward": float(action["reward"]), "terminated": bool(action["terminated"]),
                                       "truncated": bool(action["truncated"]),
                                       "robot_state": [float(x) for x in np.ravel(action["robot_state"])]})
        self._add("state", t_ns, {"timestamp": _time(t_ns), "episode": episode, "step": step,
                                  **{k: [float(x) for x in np.ravel(state[k])] for k in self.fields}})
        self.frames += 1

    def add_episode(self, episode: int, meta: dict) -> None:
        self.w.add_metadata(f"episode-{episode:06d}", {k: str(v) for k, v in meta.items()})

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None:
            self.w.add_metadata("shard", {"frames": str(self.frames)})
            self.w.finish()
        self._f.flush()
        os.fsync(self._f.fileno())
        self._f.close()
        if exc_type is None:
            write_json_atomic(digest_path(self.path), {"sha256": sha256_file(self.tmp)})
            os.replace(self.tmp, self.path)
        else:
            self.tmp.unlink(missing_ok=True)
        return False


def digest_path(path: Path) -> Path:
    return Path(path).with_name(Path(path).name + ".sha256")


def intact(path: Path) -> bool:
    """Is this finished shard the file its writer renamed into place (the recorded sha256 matches)?"""
    try:
        return json.loads(digest_path(path).read_text())["sha256"] == sha256_file(path)
    except (OSError, ValueError, KeyError, TypeError):
        return False


class DamagedShard(UserError):
    def __init__(self, path: Path, why: str):
        super().__init__(f"{path} is damaged ({why})", "collect it again (decoup collect with the same settings; "
                         "a dataset artifact that fails its sha256 check is refused, delete it)")


def _read_errors() -> tuple[type[Exception], ...]:
    """What a damaged file raises from the reader (chunks are zstd-compressed: a flipped bit in one usually fails
    decompression before its CRC is checked)."""
    from mcap.exceptions import McapError
    from zstandard import ZstdError

    return McapError, ZstdError, ValueError, KeyError, TypeError, EOFError, OSError, struct.error


def read_frames(path: Path) -> Iterator[dict]:
    """Frames of a shard in order: {t_ns, episode, step, xyz, rgb, mask, state: {field: array}}, and in
    demonstration shards action: {action, reward, terminated, truncated, robot_state}. A chunk that fails its CRC,
    or a message that does not decode, raises DamagedShard."""
    try:
        yield from _frames(path)
    except _read_errors() as exc:
        first = str(exc).splitlines()[0][:100] if str(exc) else ""
        raise DamagedShard(path, f"{type(exc).__name__}: {first}") from exc


def _frames(path: Path) -> Iterator[dict]:
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        points, action = None, None
        for schema, channel, message in make_reader(f, validate_crcs=True).iter_messages():
            msg = json.loads(message.data)
            if channel.topic == "/robot/points":
                points = decode_points(base64.b64decode(msg["data"]))
            elif channel.topic == "/action":
                action = {k: np.asarray(msg[k], dtype=np.float32) if k in ("action", "robot_state") else msg[k]
                          for k in ("action", "reward", "terminated", "truncated", "robot_state")}
            elif channel.topic == "/object_state":
                state = {k: np.asarray(v, dtype=np.float32) for k, v in msg.items()
                         if k not in ("timestamp", "episode", "step")}
                xyz, rgb, mask = points
                frame = dict(t_ns=message.log_time, episode=msg["episode"], step=msg["step"], xyz=xyz, rgb=rgb,
                             mask=mask, state=state)
                if action is not None:
                    frame["action"], action = action, None
                yield frame


def shard_metadata(path: Path) -> dict[str, dict]:
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        return {m.name: dict(m.metadata) for m in make_reader(f).iter_metadata()}


def readable(path: Path, data: bool = False) -> bool:
    """Does the file read back as a complete MCAP file (summary and metadata, and with data=True every message
    through its chunk's CRC)? False for a truncated, damaged or foreign one."""
    from mcap.reader import make_reader

    try:
        shard_metadata(path)
        if data:
            with open(path, "rb") as f:
                for _ in make_reader(f, validate_crcs=True).iter_messages():
                    pass
        return True
    except _read_errors():
        return False
