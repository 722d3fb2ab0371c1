"""Foxglove channels: the robots, their paths and the desired formation slots in 3D.

Alongside the project's own channels, a recording carries messages with Foxglove's
well-known schemas, JSON-encoded, so Foxglove's 3D panel shows the run without any setup:

- ``/tf`` (``foxglove.FrameTransforms``): a frame per robot under ``world``, each robot's
  transform in its own message at its own stamp;
- ``/scene`` (``foxglove.SceneUpdate``): each robot as an arrow with its id, its recent path,
  and, for each follower, its desired slot computed from its leaders' true poses (``l-phi``:
  ``p1 + l_d (cos(theta1 + phi_d), sin(theta1 + phi_d))``; ``l-l``: the intersection of the
  two distance circles on the follower's side) with a line from the follower to it.

:class:`FoxgloveTap` turns robot states into these messages at modest rates (``/tf`` 20 Hz
per robot, ``/scene`` 5 Hz) for the recorder and for recorded simulations alike. The JSON
schemas below describe exactly the fields written, after Foxglove's message definitions.
"""

from __future__ import annotations

import math
from collections import deque

import msgspec

from swarm import config as cfg
from swarm.model import formation
from swarm.model.unicycle import Pose

FRAME_TRANSFORMS = "foxglove.FrameTransforms"
SCENE_UPDATE = "foxglove.SceneUpdate"
TF_TOPIC = "/tf"
SCENE_TOPIC = "/scene"
# m between a trail's points. Every scene repeats every trail, so the spacing sets half a
# recording's size: 2 cm made scenes 21 of a 40-robot run's 44 MB. At 5 cm a chord of a 1 m
# radius turn strays 0.3 mm from the arc, well under the line's 3 cm width.
TRAIL_STEP = 0.05

_NUM = {"type": "number"}
_TIME = {"type": "object", "required": ["sec", "nsec"],
         "properties": {"sec": {"type": "integer", "minimum": 0},
                        "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999}}}
_VEC3 = {"type": "object", "required": ["x", "y", "z"],
         "properties": {"x": _NUM, "y": _NUM, "z": _NUM}}
_QUAT = {"type": "object", "required": ["x", "y", "z", "w"],
         "properties": {"x": _NUM, "y": _NUM, "z": _NUM, "w": _NUM}}
_POSE = {"type": "object", "required": ["position", "orientation"],
         "properties": {"position": _VEC3, "orientation": _QUAT}}
_COLOR = {"type": "object", "required": ["r", "g", "b", "a"],
          "properties": {k: {"type": "number", "minimum": 0, "maximum": 1} for k in "rgba"}}


def _array(item: dict) -> dict:
    return {"type": "array", "items": item}


_ARROW = {"type": "object", "properties": {
    "pose": _POSE, "shaft_length": _NUM, "shaft_diameter": _NUM, "head_length": _NUM,
    "head_diameter": _NUM, "color": _COLOR}}
_SPHERE = {"type": "object", "properties": {"pose": _POSE, "size": _VEC3, "color": _COLOR}}
_LINE = {"type": "object", "properties": {
    "type": {"type": "integer", "enum": [0, 1, 2]}, "pose": _POSE, "thickness": _NUM,
    "scale_invariant": {"type": "boolean"}, "points": _array(_VEC3), "color": _COLOR,
    "colors": _array(_COLOR), "indices": _array({"type": "integer"})}}
_TEXT = {"type": "object", "properties": {
    "pose": _POSE, "billboard": {"type": "boolean"}, "font_size": _NUM,
    "scale_invariant": {"type": "boolean"}, "color": _COLOR, "text": {"type": "string"}}}

SCHEMAS = {
    FRAME_TRANSFORMS: {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": FRAME_TRANSFORMS,
        "description": "A set of transforms between frames (Foxglove schema)",
        "type": "object", "required": ["transforms"],
        "properties": {"transforms": _array({
            "type": "object",
            "required": ["timestamp", "parent_frame_id", "child_frame_id", "translation",
                         "rotation"],
            "properties": {"timestamp": _TIME, "parent_frame_id": {"type": "string"},
                           "child_frame_id": {"type": "string"}, "translation": _VEC3,
                           "rotation": _QUAT}})},
    },
    SCENE_UPDATE: {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": SCENE_UPDATE,
        "description": "An update to the entities of a 3D scene (Foxglove schema)",
        "type": "object", "required": ["deletions", "entities"],
        "properties": {
            "deletions": _array({"type": "object"}),
            "entities": _array({
                "type": "object", "required": ["timestamp", "frame_id", "id"],
                "properties": {
                    "timestamp": _TIME, "frame_id": {"type": "string"},
                    "id": {"type": "string"}, "lifetime": _TIME,
                    "frame_locked": {"type": "boolean"},
                    "metadata": _array({"type": "object"}),
                    "arrows": _array(_ARROW), "cubes": _array({"type": "object"}),
                    "spheres": _array(_SPHERE), "cylinders": _array({"type": "object"}),
                    "lines": _array(_LINE), "triangles": _array({"type": "object"}),
                    "texts": _array(_TEXT), "models": _array({"type": "object"}),
                }})},
    },
}

_PALETTE = [(0.12, 0.47, 0.71), (1.0, 0.5, 0.05), (0.17, 0.63, 0.17), (0.84, 0.15, 0.16),
            (0.58, 0.4, 0.74), (0.55, 0.34, 0.29), (0.89, 0.47, 0.76), (0.5, 0.5, 0.5),
            (0.74, 0.74, 0.13), (0.09, 0.75, 0.81)]
_POINT = msgspec.json.Encoder()
_IDENTITY = {"position": {"x": 0.0, "y": 0.0, "z": 0.0},
             "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}


def _stamp(ns: int) -> dict:
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def _quat(theta: float) -> dict:
    return {"x": 0.0, "y": 0.0, "z": math.sin(theta / 2), "w": math.cos(theta / 2)}


def _color(i: int, a: float = 1.0) -> dict:
    r, g, b = _PALETTE[i % len(_PALETTE)]
    return {"r": r, "g": g, "b": b, "a": a}


def _empty_entity(ns: int, frame: str, eid: str) -> dict:
    return {"timestamp": _stamp(ns), "frame_id": frame, "id": eid,
            "lifetime": {"sec": 0, "nsec": 0}, "frame_locked": False, "metadata": [],
            "arrows": [], "cubes": [], "spheres": [], "cylinders": [], "lines": [],
            "triangles": [], "texts": [], "models": []}


def desired_slot(robot: cfg.Robot, poses: dict[str, Pose]) -> tuple[float, float] | None:
    """Where ``robot`` should be (m, world frame) given its leaders' poses; None if unknown."""
    rel = robot.relation
    if rel is None:
        return None
    leaders, own = [poses.get(lid) for lid in rel.leaders], poses.get(robot.id)
    if None in leaders or (own is None and rel.scheme == "l-l"):  # l-l: own picks the side
        return None
    return formation.slot(rel, own, leaders)


class FoxgloveTap:
    """Foxglove messages from a stream of robot states.

    Parameters
    ----------
    config : Config or None
        The formation (for robot colours and desired slots); without it, no slots are drawn.
    write : callable
        ``write(topic, schema_name, message_dict, log_time_ns)``.
    tf_hz, scene_hz : float
        Rates of ``/tf`` and ``/scene`` messages (in the states' own time).
    trail : float
        Length of the drawn path, m: a point every :data:`TRAIL_STEP` m of travel.
    """

    def __init__(self, config: cfg.Config | None, write, tf_hz: float = 20.0,
                 scene_hz: float = 5.0, trail: float = 6.0) -> None:
        self.config, self.write = config, write
        self.tf_period, self.scene_period = 1.0 / tf_hz, 1.0 / scene_hz
        self.poses: dict[str, Pose] = {}
        self.order: list[str] = [r.id for r in config.robots] if config else []
        # Each robot's trail as its points' JSON, encoded once when the point is taken: a
        # scene repeats every point of every trail, and building and encoding them anew was
        # most of the recorder's cost for its Foxglove channels.
        self.paths: dict[str, deque[bytes]] = {}
        self._last_point: dict[str, tuple[float, float]] = {}
        self.trail_len = max(2, round(trail / TRAIL_STEP))
        self._next_tf: dict[str, float] = {}
        self._next_scene = -math.inf

    def on_state(self, robot: str, t: float, x: float, y: float, theta: float,
                 log_ns: int) -> None:
        """Take one robot state (run time ``t`` s, pose in m and rad) received at ``log_ns``."""
        if robot not in self.order:
            self.order.append(robot)
        self.poses[robot] = Pose(x, y, theta)
        path = self.paths.setdefault(robot, deque(maxlen=self.trail_len))
        last = self._last_point.get(robot)
        if last is None or math.hypot(x - last[0], y - last[1]) >= TRAIL_STEP:
            self._last_point[robot] = (x, y)
            path.append(_POINT.encode({"x": x, "y": y, "z": 0.0}))
        if t >= self._next_tf.get(robot, -math.inf):
            # One robot per message, at that robot's own stamp: frames are never a tick stale.
            self._next_tf[robot] = t + self.tf_period
            self.write(TF_TOPIC, FRAME_TRANSFORMS, self._tf(robot, log_ns), log_ns)
        if t >= self._next_scene:
            self._next_scene = t + self.scene_period
            self.write(SCENE_TOPIC, SCENE_UPDATE, self._scene(log_ns), log_ns)

    def _tf(self, rid: str, ns: int) -> dict:
        p = self.poses[rid]
        return {"transforms": [
            {"timestamp": _stamp(ns), "parent_frame_id": "world", "child_frame_id": rid,
             "translation": {"x": p[0], "y": p[1], "z": 0.0}, "rotation": _quat(p[2])}]}

    def _scene(self, ns: int) -> dict:
        entities = []
        for i, rid in enumerate(self.order):
            if rid not in self.poses:
                continue
            body = _empty_entity(ns, rid, f"robot/{rid}")
            body["arrows"].append({"pose": _IDENTITY, "shaft_length": 0.25,
                                   "shaft_diameter": 0.08, "head_length": 0.12,
                                   "head_diameter": 0.16, "color": _color(i)})
            body["texts"].append({"pose": {**_IDENTITY, "position": {"x": 0.0, "y": 0.0,
                                                                      "z": 0.3}},
                                  "billboard": True, "font_size": 14.0,
                                  "scale_invariant": True, "color": _color(i), "text": rid})
            entities.append(body)
            world = _empty_entity(ns, "world", f"path/{rid}")
            world["lines"].append({
                "type": 0, "pose": _IDENTITY, "thickness": 0.03, "scale_invariant": False,
                "points": msgspec.Raw(b"[" + b",".join(self.paths[rid]) + b"]"),
                "color": _color(i, 0.6), "colors": [], "indices": []})
            entities.append(world)
            robot = self._robot(rid)
            slot = desired_slot(robot, self.poses) if robot is not None else None
            if slot is not None:
                here = self.poses[rid]
                mark = _empty_entity(ns, "world", f"slot/{rid}")
                mark["spheres"].append({
                    "pose": {**_IDENTITY, "position": {"x": slot[0], "y": slot[1], "z": 0.0}},
                    "size": {"x": 0.2, "y": 0.2, "z": 0.02}, "color": _color(i, 0.35)})
                mark["lines"].append({
                    "type": 2, "pose": _IDENTITY, "thickness": 0.01, "scale_invariant": False,
                    "points": [{"x": here[0], "y": here[1], "z": 0.0},
                               {"x": slot[0], "y": slot[1], "z": 0.0}],
                    "color": _color(i, 0.5), "colors": [], "indices": []})
                entities.append(mark)
        return {"deletions": [], "entities": entities}

    def _robot(self, rid: str) -> cfg.Robot | None:
        if self.config is None:
            return None
        try:
            return self.config.robot(rid)
        except KeyError:
            return None
