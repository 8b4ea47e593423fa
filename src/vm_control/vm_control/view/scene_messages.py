"""A :class:`~vm_control.view.scene.SceneFrame` as Foxglove messages, on channels of one foxglove Context.

Channels (what a Foxglove 3D panel and a Plot panel read):

    /scene/transforms   foxglove.FrameTransforms (protobuf)  every frame of vm_control.view.scene
    /scene/entities     foxglove.SceneUpdate (protobuf)      arms, mobile base, object, mechanism, grasp target
    /scene/errors       JSON                                 closure_position_m, closure_orientation_rad, task_error

The same channels feed the live server (``vm-viz``) and ``scene.mcap`` (``vm-plot``): a Context
decides where they go.
"""

from __future__ import annotations

from functools import lru_cache

import foxglove
import numpy as np
from foxglove.channels import FrameTransformsChannel, SceneUpdateChannel
from foxglove.messages import (
    ArrowPrimitive, Color, CubePrimitive, CylinderPrimitive, FrameTransform, FrameTransforms, LinePrimitive,
    LinePrimitiveLineType, Point3, Pose, Quaternion, SceneEntity, SceneUpdate, SpherePrimitive, TextPrimitive,
    Timestamp, Vector3)

from vm_control.view.scene import SceneFrame, Shape, Transform
from vm_msgs_py.conversions import rotation_to_quaternion

__all__ = ['TRANSFORMS_TOPIC', 'ENTITIES_TOPIC', 'ERRORS_TOPIC', 'SceneChannels']

TRANSFORMS_TOPIC = '/scene/transforms'
ENTITIES_TOPIC = '/scene/entities'
ERRORS_TOPIC = '/scene/errors'
_ERRORS_SCHEMA = {
    'type': 'object',
    'title': 'vm.ClosureError',
    'properties': {
        'closure_position_m': {'type': 'number', 'description': "the controller's closure position error [m]"},
        'closure_orientation_rad': {'type': 'number', 'description': 'closure orientation error [rad]'},
        'task_error': {'type': 'number', 'description': 'task error norm [task units]'},
    },
}


class SceneChannels:
    """The scene's three channels in ``context``; :meth:`log` writes one frame to every sink of it."""

    def __init__(self, context: foxglove.Context) -> None:
        self.transforms = FrameTransformsChannel(TRANSFORMS_TOPIC, context=context)
        self.entities = SceneUpdateChannel(ENTITIES_TOPIC, context=context)
        self.errors = foxglove.Channel(ERRORS_TOPIC, schema=_ERRORS_SCHEMA, context=context)

    def log(self, frame: SceneFrame, log_time_ns: int) -> None:
        """One frame, logged at ``log_time_ns`` (the message times of a file; the live server's too)."""
        self.transforms.log(FrameTransforms(transforms=[_transform(t) for t in frame.transforms]),
                            log_time=log_time_ns)
        self.entities.log(SceneUpdate(entities=[
            SceneEntity(timestamp=_stamp(e.stamp_ns), frame_id=e.frame, id=e.id, frame_locked=True,
                        **_primitives(e.shapes))
            for e in frame.entities]), log_time=log_time_ns)
        if frame.closure_error is not None:
            metres, radians = frame.closure_error
            errors = {'closure_position_m': metres, 'closure_orientation_rad': radians}
            if frame.task_error is not None:
                errors['task_error'] = frame.task_error
            self.errors.log(errors, log_time=log_time_ns)

    def close(self) -> None:
        for channel in (self.transforms, self.entities, self.errors):
            channel.close()


def _primitives(shapes: tuple[Shape, ...]) -> dict[str, list]:
    """SceneEntity keyword arguments: the shapes sorted into Foxglove's primitive lists."""
    out: dict[str, list] = {'cylinders': [], 'cubes': [], 'spheres': [], 'arrows': [], 'lines': [], 'texts': []}
    for s in shapes:
        pose, color = _pose(s.pose), _color(s.color)
        if s.kind == 'cylinder':
            out['cylinders'].append(CylinderPrimitive(pose=pose, size=_size(s.size), bottom_scale=1.0,
                                                      top_scale=1.0, color=color))
        elif s.kind == 'box':
            out['cubes'].append(CubePrimitive(pose=pose, size=_size(s.size), color=color))
        elif s.kind == 'sphere':
            out['spheres'].append(SpherePrimitive(pose=pose, size=_size(s.size), color=color))
        elif s.kind == 'arrow':
            length, shaft, head = s.size
            out['arrows'].append(ArrowPrimitive(pose=pose, shaft_length=0.75 * length, shaft_diameter=shaft,
                                                head_length=0.25 * length, head_diameter=head, color=color))
        elif s.kind == 'line':
            out['lines'].append(LinePrimitive(type=LinePrimitiveLineType.LineStrip, pose=pose, thickness=s.size[0],
                                              points=[Point3(x=x, y=y, z=z) for x, y, z in s.points.tolist()],
                                              color=color))
        elif s.kind == 'text':
            out['texts'].append(TextPrimitive(pose=pose, billboard=True, font_size=s.size[0], color=color,
                                              text=s.text))
        else:
            raise ValueError(f'shape kind {s.kind!r}: not one of cylinder, box, sphere, arrow, line, text')
    return out


@lru_cache(maxsize=256)
def _color(rgba: tuple[float, float, float, float]) -> Color:
    """Shapes keep their colour and size from frame to frame: each is built once."""
    return Color(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3])


@lru_cache(maxsize=256)
def _size(size: tuple[float, float, float]) -> Vector3:
    return Vector3(x=float(size[0]), y=float(size[1]), z=float(size[2]))


def _stamp(ns: int) -> Timestamp:
    return Timestamp(sec=ns // 1_000_000_000, nsec=ns % 1_000_000_000)


def _quaternion(rows: list) -> Quaternion:
    x, y, z, w = rotation_to_quaternion(rows)
    return Quaternion(x=x, y=y, z=z, w=w)


def _transform(t: Transform) -> FrameTransform:
    rows = t.matrix.tolist()
    return FrameTransform(timestamp=_stamp(t.stamp_ns), parent_frame_id=t.parent, child_frame_id=t.child,
                          translation=Vector3(x=rows[0][3], y=rows[1][3], z=rows[2][3]), rotation=_quaternion(rows))


def _pose(T: np.ndarray) -> Pose:
    rows = T.tolist()       # one conversion; the quaternion reads the rotation block of these rows
    return Pose(position=Vector3(x=rows[0][3], y=rows[1][3], z=rows[2][3]), orientation=_quaternion(rows))
