"""The cell as a 3D scene: frames, the arms drawn from their URDFs, the object, the grasp target.

One :class:`CellScene` per scenario turns one :class:`CellState` (both arms' measured joints, the
base's odometry, the mechanism reference, the controller's errors) into a :class:`SceneFrame`:
named frames as transforms and shapes in those frames. The live view (``vm-viz``) and the recorded
view (``scene.mcap`` from ``vm-plot``) both draw from here, so what a user watches live and what
they open after the run are the same scene. numpy and pinocchio only: the Foxglove encoding is
:mod:`vm_control.view.scene_messages`.

Frames (parent -> child):

    world -> <arm1>/base                the scenario's placement of arm 1
    world -> mobile_base -> <arm2>/base the base's odometry (odom = world) and its arm mount; or
    world -> <arm2>/base                without a mobile base, the scenario's placement
    <arm>/base -> <arm>/flange          forward kinematics of the measured joints
    <arm1>/flange -> mechanism          T01 T0*(q0 reference): the virtual mechanism's tip
    <arm1>/flange -> T0                 T01 T0*(q0 reference) T02: the commanded grasp of arm 2
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from vm_control.method.frames import planar_pose
from vm_control.method.scenario import Scenario

__all__ = ['CellState', 'Shape', 'Entity', 'Transform', 'SceneFrame', 'CellScene', 'WORLD', 'world_poses', 'compose']

WORLD = 'world'
_OBJECT_COLOR = (0.1, 0.6, 0.9, 1.0)
_TARGET_COLOR = (0.2, 0.9, 0.2, 0.5)
_MECHANISM_COLOR = (0.9, 0.2, 0.8, 1.0)
_AXIS_COLORS = ((1.0, 0.0, 0.0, 1.0), (0.0, 0.8, 0.0, 1.0), (0.0, 0.3, 1.0, 1.0))
_TEXT_COLOR = (1.0, 1.0, 1.0, 1.0)
_GRASP_DIAMETER_M = 0.04
_TARGET_DIAMETER_M = 0.06
_AXIS_LENGTH_M = 0.08
_TEXT_HEIGHT_M = 0.25           # the closure error's label, above the grasps


@dataclass
class CellState:
    """What the cell measured and commanded at one instant; a missing part is None."""

    q1: np.ndarray                  # [rad] arm 1's measured joints
    stamp1_ns: int                  # its joint state's header stamp
    q2: np.ndarray                  # [rad] arm 2's
    stamp2_ns: int
    base_xytheta: tuple[float, float, float] | None = None    # odometry of the mobile base [m, m, rad]
    base_stamp_ns: int = 0
    q0_reference: np.ndarray | None = None                    # the mechanism's reference joints (task: joints)
    closure_error: tuple[float, float] | None = None          # the controller's [m], [rad]
    task_error: float | None = None                           # [task units]


@dataclass(frozen=True)
class Shape:
    """One primitive in its entity's frame: a cylinder (axis z), box, sphere, arrow (along x), line or text.

    ``size``: cylinder (diameter, diameter, height); box and sphere (x, y, z) extents; arrow (length,
    shaft diameter, head diameter); text (font size [m], 0, 0).
    """

    kind: str
    pose: np.ndarray                # (4, 4) in the entity's frame
    size: tuple[float, float, float]
    color: tuple[float, float, float, float]
    points: np.ndarray | None = None    # line: (N, 3) in the entity's frame
    text: str = ''


@dataclass(frozen=True)
class Entity:
    id: str
    frame: str
    stamp_ns: int
    shapes: tuple[Shape, ...]


@dataclass(frozen=True)
class Transform:
    parent: str
    child: str
    stamp_ns: int
    matrix: np.ndarray              # (4, 4): the child's pose in the parent


@dataclass
class SceneFrame:
    stamp_ns: int
    transforms: list[Transform] = field(default_factory=list)
    entities: list[Entity] = field(default_factory=list)
    closure_error: tuple[float, float] | None = None
    task_error: float | None = None


class _Drawing:
    """An articulated model with its URDF visuals: the shapes at a configuration."""

    def __init__(self, model: pin.Model, visuals: pin.GeometryModel) -> None:
        self.model, self.visuals = model, visuals
        self.data, self.geometry_data = model.createData(), visuals.createData()
        # (index, kind, size, colour) of each shape that is drawn: fixed for the model's life
        self.drawn = [(i, kind, size, tuple(float(c) for c in g.meshColor))
                      for i, (g, (kind, size)) in enumerate(zip(visuals.geometryObjects,
                                                                 map(_shape_kind, visuals.geometryObjects)))
                      if kind is not None]

    def shapes(self, q: np.ndarray) -> tuple[Shape, ...]:
        pin.forwardKinematics(self.model, self.data, q)
        pin.updateGeometryPlacements(self.model, self.data, self.visuals, self.geometry_data)
        placements = self.geometry_data.oMg
        return tuple(Shape(kind, placements[i].homogeneous, size, color) for i, kind, size, color in self.drawn)


def _shape_kind(g: pin.GeometryObject) -> tuple[str | None, tuple[float, float, float]]:
    """('cylinder' | 'box' | 'sphere' | None, size) of a coal shape; meshes are not drawn."""
    shape = g.geometry
    name = type(shape).__name__
    if name == 'Cylinder':
        d = 2.0 * shape.radius
        return 'cylinder', (d, d, 2.0 * shape.halfLength)
    if name == 'Box':
        return 'box', tuple(float(v) for v in 2.0 * np.asarray(shape.halfSide))
    if name == 'Sphere':
        d = 2.0 * shape.radius
        return 'sphere', (d, d, d)
    return None, (0.0, 0.0, 0.0)


class CellScene:
    """The scene of one scenario's cell; :meth:`frame` draws one instant. Not thread-safe (pinocchio data)."""

    def __init__(self, scenario: Scenario) -> None:
        sc = scenario
        vr = sc.virtual_robot
        self.scenario = sc
        self.arm1_base, self.arm2_base = f'{sc.arm1.namespace}/base', f'{sc.arm2.namespace}/base'
        self.arm1_flange, self.arm2_flange = f'{sc.arm1.namespace}/flange', f'{sc.arm2.namespace}/flange'
        self._arms = [(sc.arm1, _Drawing(sc.arm1.model.model, sc.arm1.model.visual_model())),
                      (sc.arm2, _Drawing(sc.arm2.model.model, sc.arm2.model.visual_model()))]
        self._base = None
        if sc.mobile_base is not None:
            base = sc.mobile_base.model
            self._base = _Drawing(base.model, base.visual_model())
        self._mechanism = vr.mechanism
        self._mechanism_data = vr.mechanism.model.createData()
        self._T01, self._T02 = vr.T01, vr.T02
        self.frames = [WORLD, self.arm1_base, self.arm2_base, self.arm1_flange, self.arm2_flange,
                       'mechanism', 'T0'] + (['mobile_base'] if self._base is not None else [])

    def frame(self, state: CellState) -> SceneFrame:
        """The scene at ``state``: every frame and shape that the state determines."""
        sc = self.scenario
        stamp = max(state.stamp1_ns, state.stamp2_ns)
        out = SceneFrame(stamp, closure_error=state.closure_error, task_error=state.task_error)
        T_w_b1 = sc.arm1.T_world_base
        out.transforms.append(Transform(WORLD, self.arm1_base, stamp, T_w_b1))
        T_w_b2 = self._base2_in_world(state, out)
        (arm1, drawing1), (arm2, drawing2) = self._arms
        T_b1_f1 = arm1.model.fk(state.q1)
        T_b2_f2 = arm2.model.fk(state.q2)
        out.transforms.append(Transform(self.arm1_base, self.arm1_flange, state.stamp1_ns, T_b1_f1))
        out.entities.append(Entity(sc.arm1.key, self.arm1_base, state.stamp1_ns, drawing1.shapes(state.q1)))
        if T_w_b2 is not None:
            out.transforms.append(Transform(self.arm2_base, self.arm2_flange, state.stamp2_ns, T_b2_f2))
            out.entities.append(Entity(sc.arm2.key, self.arm2_base, state.stamp2_ns, drawing2.shapes(state.q2)))
            self._add_object(out, T_w_b1 @ T_b1_f1, T_w_b2 @ T_b2_f2, stamp, state)
        if state.q0_reference is not None:
            self._add_mechanism(out, state.q0_reference, stamp)
        return out

    def _base2_in_world(self, state: CellState, out: SceneFrame) -> np.ndarray | None:
        """World pose of arm 2's base (and the mobile base's frame and shapes); None without odometry yet."""
        sc = self.scenario
        if self._base is None:
            out.transforms.append(Transform(WORLD, self.arm2_base, out.stamp_ns, sc.arm2.T_world_base))
            return sc.arm2.T_world_base
        if state.base_xytheta is None:
            return None
        x, y, theta = state.base_xytheta
        T_w_base = planar_pose(x, y, theta)
        T_base_mount = sc.mobile_base.model.T_base_mount
        out.transforms.append(Transform(WORLD, 'mobile_base', state.base_stamp_ns, T_w_base))
        out.transforms.append(Transform('mobile_base', self.arm2_base, state.base_stamp_ns, T_base_mount))
        q = sc.mobile_base.model.q_from_xytheta(x, y, theta)
        out.entities.append(Entity('mobile_base', WORLD, state.base_stamp_ns, self._base.shapes(q)))
        return T_w_base @ T_base_mount

    def _add_object(self, out: SceneFrame, T_w_f1: np.ndarray, T_w_f2: np.ndarray, stamp: int,
                    state: CellState) -> None:
        """The held object between the measured grasps, and the closure error as a label above it."""
        p1, p2 = T_w_f1[:3, 3], T_w_f2[:3, 3]
        d = (_GRASP_DIAMETER_M,) * 3
        shapes = [Shape('line', np.eye(4), (0.01, 0.0, 0.0), _OBJECT_COLOR, points=np.array([p1, p2])),
                  Shape('sphere', _at(p1), d, _OBJECT_COLOR), Shape('sphere', _at(p2), d, _OBJECT_COLOR)]
        if state.closure_error is not None:
            metres, radians = state.closure_error
            label = f'closure {1e3 * metres:.2f} mm, {1e3 * radians:.2f} mrad'
            shapes.append(Shape('text', _at((p1 + p2) / 2 + [0.0, 0.0, _TEXT_HEIGHT_M]), (0.04, 0.0, 0.0),
                                _TEXT_COLOR, text=label))
        out.entities.append(Entity('object', WORLD, stamp, tuple(shapes)))

    def _add_mechanism(self, out: SceneFrame, q0: np.ndarray, stamp: int) -> None:
        """The virtual mechanism at its reference, from arm 1's flange: a line through its joints to the
        tip, and the grasp arm 2 is commanded to (frame T0) as axes in a translucent sphere."""
        model, data = self._mechanism.model, self._mechanism_data
        q0 = self._mechanism.check_q(q0)
        pin.framesForwardKinematics(model, data, q0)
        T_tip = data.oMf[self._mechanism.tip_frame_id].homogeneous
        joints = [self._T01 @ data.oMi[i].homogeneous for i in range(1, model.njoints)]
        points = np.array([self._T01[:3, 3]] + [T[:3, 3] for T in joints] + [(self._T01 @ T_tip)[:3, 3]])
        T_f1_mech = self._T01 @ T_tip
        T_f1_target = T_f1_mech @ self._T02
        out.transforms.append(Transform(self.arm1_flange, 'mechanism', stamp, T_f1_mech))
        out.transforms.append(Transform(self.arm1_flange, 'T0', stamp, T_f1_target))
        joint_d = (0.6 * _GRASP_DIAMETER_M,) * 3
        shapes = [Shape('line', np.eye(4), (0.006, 0.0, 0.0), _MECHANISM_COLOR, points=points)]
        shapes += [Shape('sphere', _at(T[:3, 3]), joint_d, _MECHANISM_COLOR) for T in joints]
        out.entities.append(Entity('mechanism', self.arm1_flange, stamp, tuple(shapes)))
        target = [Shape('sphere', np.eye(4), (_TARGET_DIAMETER_M,) * 3, _TARGET_COLOR)]
        for axis, color in enumerate(_AXIS_COLORS):
            target.append(Shape('arrow', _axis_pose(axis), (_AXIS_LENGTH_M, 0.006, 0.012), color))
        out.entities.append(Entity('grasp_target', 'T0', stamp, tuple(target)))


def _at(p) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = p
    return T


def _axis_pose(axis: int) -> np.ndarray:
    """Pose whose x axis (an arrow's direction) is the frame's ``axis``."""
    T = np.eye(4)
    if axis == 1:
        T[:3, :3] = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]
    elif axis == 2:
        T[:3, :3] = [[0, 0, -1], [0, 1, 0], [1, 0, 0]]
    return T


def world_poses(frame: SceneFrame) -> dict[str, np.ndarray]:
    """Every frame's pose in the world, composed from the frame's transforms (for checks and figures)."""
    return compose({t.child: (t.parent, t.matrix) for t in frame.transforms})


def compose(parent_of: dict[str, tuple[str, np.ndarray]]) -> dict[str, np.ndarray]:
    """World poses from child -> (parent, pose in the parent); frames not linked to the world are left out."""
    poses = {WORLD: np.eye(4)}

    def pose(name: str) -> np.ndarray | None:
        if name not in poses:
            link = parent_of.get(name)
            parent = None if link is None else pose(link[0])
            if parent is None:
                return None
            poses[name] = parent @ link[1]
        return poses[name]

    for name in list(parent_of):
        pose(name)
    return poses
