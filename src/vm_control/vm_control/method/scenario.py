"""Scenario files: the robots, where they stand, the virtual mechanism, the task, the controller.

    from vm_control.method.scenario import load_scenario
    sc = load_scenario('config/scenarios/sim_lwr_pa10_mobile.yaml')
    vr = sc.virtual_robot

Every key is checked (see ``config_reader``); the format is documented in config/scenarios/README.md.
"""

from __future__ import annotations

import dataclasses
import math
import pathlib
from dataclasses import dataclass

import numpy as np
from vm_description.base_motion import BaseCircle, BaseStill
from vm_description.frames import pose
from vm_description.robots import ArmModel, MobileBaseModel, load_arm, load_mobile_base

from vm_description.yaml_files import load_yaml
from vm_control.method.config_reader import Section
from vm_control.method.controller import Gains, NullSpaceSettings, VmController
from vm_control.errors import ConfigError
from vm_control.method.frames import inverse, orientation_error
from vm_control.method.ik import PRIORITIES, DampingSettings, ExtendedJacobianIk
from vm_control.method.limits import JointLimits
from vm_control.method.mechanism import JOINT_TYPES, MechanismJoint, VirtualMechanism
from vm_control.method.perturbation import VelocityPerturbation
from vm_control.method.trajectories import Phase, PhasedMotion, WoolWinding
from vm_control.method.virtual_robot import VirtualRobot

_AXES = {'x': (1.0, 0.0, 0.0), 'y': (0.0, 1.0, 0.0), 'z': (0.0, 0.0, 1.0),
         '-x': (-1.0, 0.0, 0.0), '-y': (0.0, -1.0, 0.0), '-z': (0.0, 0.0, -1.0)}


@dataclass
class ArmSetup:
    """One arm as placed in the scenario."""

    key: str                       # 'arm1' or 'arm2'
    model: ArmModel
    namespace: str                 # ROS namespace of the arm, e.g. 'left_arm'
    q_init: np.ndarray             # [rad] (arm 2: a guess; the chain is closed at start)
    T_world_base: np.ndarray       # pose of the arm base in the world (arm 2 on a base: at t = 0)


@dataclass
class MobileBaseSetup:
    """The mobile base carrying arm 2: its model, start pose on the floor and motion."""

    model: MobileBaseModel
    start: np.ndarray              # (x, y, theta) [m, m, rad] at t = 0
    motion: BaseCircle | BaseStill

    def mount_pose(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """World pose of the arm mount at t and its world velocity (linear of the mount origin, angular)."""
        (x, y, theta), (vx, vy, w) = self.motion.sample(t, self.start)
        T = self.model.mount_pose(x, y, theta)
        r = T[:3, 3] - np.array([x, y, 0.0])
        omega = np.array([0.0, 0.0, w])
        v = np.array([vx, vy, 0.0]) + np.cross(omega, r)
        return T, np.concatenate([v, omega])


@dataclass
class ControllerSettings:
    rate_hz: float
    priority: str
    gains: Gains
    damping: DampingSettings
    nullspace: NullSpaceSettings
    weights: np.ndarray            # (p,) diagonal of W
    limit_margin: float            # [rad] (arm joints)

    def problems(self, vr: VirtualRobot) -> list[tuple[str, str]]:
        """(key, message) for every value that cannot work with this virtual robot."""
        found = []
        if not (math.isfinite(self.rate_hz) and 1.0 <= self.rate_hz <= 10000.0):
            found.append(('rate_hz', f'expected 1 to 10000 [Hz], got {self.rate_hz}'))
        if self.priority not in PRIORITIES:
            found.append(('priority', f'expected one of {PRIORITIES}, got {self.priority!r}'))
        weights = np.asarray(self.weights, dtype=float)
        if weights.shape != (vr.p,) or not np.all(np.isfinite(weights)) or not np.all(weights > 0.0):
            found.append(('weights', f'expected {vr.p} finite values > 0, got {weights.tolist()}'))
        fastest = float(np.max(np.concatenate([vr.dq_max[vr.s1], vr.dq_max[vr.s2]])))
        if not found and not self.limit_margin > fastest / self.rate_hz:
            found.append(('limit_margin', f'must exceed dq_max * dt = {fastest / self.rate_hz:.4g} rad so that no '
                                          f'step crosses a limit, got {self.limit_margin}'))
        return found


@dataclass
class Scenario:
    name: str
    path: pathlib.Path
    description: str
    arm1: ArmSetup
    arm2: ArmSetup
    mobile_base: MobileBaseSetup | None
    virtual_robot: VirtualRobot
    q0_init: np.ndarray
    trajectory: WoolWinding | PhasedMotion
    controller: ControllerSettings
    launch: dict | None = None     # the node suite (read and checked by vm_control.tools.launch_spec)
    perturbations: tuple[VelocityPerturbation, ...] = ()   # added to the commands in a task phase

    @property
    def task_names(self) -> list[str]:
        """Names of the task coordinates: the mechanism's joints, or x, y, z of a position task."""
        mech = self.virtual_robot.mechanism
        return list(mech.joint_names) if mech.task == 'joints' else ['x', 'y', 'z']

    def closure_reference(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Pose of base 2 in base 1 at t and its velocity (linear of the base-2 origin, angular), base 1."""
        T_w_b1 = self.arm1.T_world_base
        if self.mobile_base is None:
            return inverse(T_w_b1) @ self.arm2.T_world_base, np.zeros(6)
        T_w_b2, V_w = self.mobile_base.mount_pose(t)
        R_b1_w = T_w_b1[:3, :3].T
        V = np.concatenate([R_b1_w @ V_w[:3], R_b1_w @ V_w[3:]])
        return inverse(T_w_b1) @ T_w_b2, V

    def joint_limits(self) -> JointLimits:
        vr = self.virtual_robot
        margin = np.full(vr.p, self.controller.limit_margin)
        margin[vr.s0] = 0.01 * np.maximum(1.0, np.where(np.isfinite(vr.q_upper[vr.s0] - vr.q_lower[vr.s0]),
                                                         vr.q_upper[vr.s0] - vr.q_lower[vr.s0], 1.0))
        return JointLimits(lower=vr.q_lower, upper=vr.q_upper, dq_max=vr.dq_max, margin=margin)

    def override_controller(self, **changes) -> None:
        """Replace controller settings (rate_hz, priority, gains, ...) and check them as the loader does.

        Raises:
            ConfigError: a changed value is out of range, naming it.
        """
        updated = dataclasses.replace(self.controller, **changes)
        problems = updated.problems(self.virtual_robot)
        if problems:
            raise ConfigError('; '.join(f'controller.{key}: {message}' for key, message in problems))
        self.controller = updated

    def make_controller(self) -> VmController:
        s = self.controller
        ik = ExtendedJacobianIk(self.virtual_robot.p, self.virtual_robot.mechanism.task_dim, s.weights, s.priority,
                                s.damping)
        return VmController(self.virtual_robot, self.trajectory, ik, self.joint_limits(), s.gains, s.nullspace)

    def initial_configuration(self) -> tuple[np.ndarray, np.ndarray]:
        """(q1, q2) at t = 0: arm 1 as given, arm 2 solved so that both hold the object at q0_init."""
        T_ref, _ = self.closure_reference(0.0)
        q2 = close_chain(self.virtual_robot, self.arm1.q_init, self.q0_init, T_ref, self.arm2.q_init)
        return self.arm1.q_init.copy(), q2


def close_chain(vr: VirtualRobot, q1: np.ndarray, q0: np.ndarray, T_b1_b2: np.ndarray, q2_guess: np.ndarray,
                iterations: int = 200, tol_m: float = 1e-10) -> np.ndarray:
    """q2 with T1(q1) T0(q0) T2(q2)^-1 = T_b1_b2 (damped Newton on arm 2, within its limits).

    Raises:
        ConfigError: arm 2 cannot reach the grasp from the guess.
    """
    T_target = inverse(T_b1_b2) @ vr.arm1.fk(q1) @ vr.object_pose(vr.mechanism.fk(q0))
    q2 = vr.arm2.check_q(q2_guess, 'arm2.q_init').copy()
    for _ in range(iterations):
        T, J = vr.arm2.fk_jacobian(q2)
        err = np.concatenate([T_target[:3, 3] - T[:3, 3], orientation_error(T_target[:3, :3], T[:3, :3])])
        if np.linalg.norm(err) < tol_m:
            return q2
        step = J.T @ np.linalg.solve(J @ J.T + 1e-6 * np.eye(6), err)
        q2 = np.clip(q2 + step, vr.arm2.q_lower, vr.arm2.q_upper)
    raise ConfigError(f'arm 2 cannot reach the grasp pose from arm2.q_init (residual {np.linalg.norm(err):.3g}); '
                      f'move the bases closer or give a better q_init')


def load_scenario(path: str | pathlib.Path) -> Scenario:
    """Read and check a scenario file; build the robots, the mechanism and the virtual robot.

    Raises:
        ConfigError: the file is missing, is not YAML, or any key is unknown, missing or of the wrong type.
    """
    path = pathlib.Path(path)
    raw = load_yaml(path, 'scenario')
    top = Section(raw, '', str(path))
    name = top.get('name', str)
    description = top.get('description', str, '')
    arms = top.section('arms')
    arm1 = _read_arm(arms.section('arm1'), 'arm1')
    arm2_section = arms.section('arm2')
    mobile = None
    if arm2_section.has('mobile_base'):
        mobile = _read_mobile_base(arm2_section.section('mobile_base'))
    arm2 = _read_arm(arm2_section, 'arm2', on_base=mobile)
    arms.done()
    grasp = top.section('grasp', required=False)
    T01, T02 = np.eye(4), pose(rpy=(np.pi, 0.0, 0.0))
    if grasp is not None:
        T01 = _read_pose(grasp, 'T01', T01)
        T02 = _read_pose(grasp, 'T02', T02)
        grasp.done()
    mechanism, q0_init = _read_mechanism(top.section('mechanism'), path.parent)
    vr = VirtualRobot(arm1.model, mechanism, arm2.model, T01, T02)
    trajectory = _read_trajectory(top.section('trajectory'))
    if trajectory.dim != mechanism.task_dim:
        raise ConfigError(f'{path}: trajectory: drives {trajectory.dim} task coordinates, the mechanism task '
                          f'{mechanism.task!r} has {mechanism.task_dim}')
    controller = _read_controller(top.section('controller'), vr)
    perturbations = tuple(_read_perturbation(p, trajectory, {'arm1': arm1.model.nq, 'arm2': arm2.model.nq})
                          for p in (top.sections('perturbations') if top.has('perturbations') else []))
    launch = top.get('launch', dict, None)
    top.done()
    return Scenario(name=name, path=path, description=description, arm1=arm1, arm2=arm2, mobile_base=mobile,
                    virtual_robot=vr, q0_init=q0_init, trajectory=trajectory, controller=controller,
                    launch=launch, perturbations=perturbations)


def _read_perturbation(s: Section, trajectory, joints_of: dict[str, int]) -> VelocityPerturbation:
    """One entry of ``perturbations`` (schema: vm_control.method.perturbation), its window in trajectory time."""
    arm = s.get('arm', str)
    if arm not in joints_of:
        raise s.error('arm', f'expected one of {sorted(joints_of)}, got {arm!r}')
    n = joints_of[arm]
    joints = s.get('joints', list)
    if not joints or not all(isinstance(j, int) and not isinstance(j, bool) and 0 <= j < n for j in joints) \
            or len(set(joints)) != len(joints):
        raise s.error('joints', f'expected distinct joint indices 0..{n - 1}, got {joints!r}')
    amplitude = s.get('amplitude_rad_s', (float, list))
    amplitude = np.full(len(joints), amplitude) if isinstance(amplitude, float) else s.vector('amplitude_rad_s',
                                                                                              len(joints))
    frequency = s.get('frequency_hz', float, 0.0)
    if frequency < 0.0:
        raise s.error('frequency_hz', f'expected >= 0 [Hz], got {frequency}')
    phase = s.get('phase', str)
    if not isinstance(trajectory, PhasedMotion):
        raise s.error('phase', 'perturbations are tied to a phase of a phased trajectory; this one has none')
    try:
        start, end = trajectory.phase_window(phase)
    except KeyError:
        raise s.error('phase', f'no such phase, expected one of {[ph.name for ph in trajectory.phases]}') from None
    offset = s.get('start_s', float, 0.0)
    duration = s.get('duration_s', float, end - start - offset)
    if not (0.0 <= offset and duration > 0.0 and start + offset + duration <= end + 1e-9):
        raise s.error('duration_s', f'the window start_s {offset:g} + duration_s {duration:g} must lie inside '
                      f'the {phase!r} phase ({end - start:g} s)')
    s.done()
    return VelocityPerturbation(arm, tuple(joints), amplitude, frequency, phase, start + offset,
                                start + offset + duration, n)


def _read_pose(section: Section, key: str, default: np.ndarray) -> np.ndarray:
    sub = section.section(key, required=False)
    if sub is None:
        return default
    T = pose(sub.vector('xyz', 3, np.zeros(3)), sub.vector('rpy', 3, np.zeros(3)))
    sub.done()
    return T


def _in_key(s: Section, key: str, load, *args):
    """Call a loader; its ConfigError gets this scenario's file and key path in front."""
    try:
        return load(*args)
    except ConfigError as exc:
        raise s.error(key, str(exc)) from exc


def _read_arm(s: Section, key: str, on_base: MobileBaseSetup | None = None) -> ArmSetup:
    model = _in_key(s, 'robot', load_arm, s.get('robot', str))
    namespace = s.get('namespace', str, key)
    q_init = s.vector('q_init', model.nq)
    try:
        model.check_q(q_init)
    except ValueError as exc:
        raise s.error('q_init', str(exc)) from exc
    outside = np.flatnonzero((q_init < model.q_lower) | (q_init > model.q_upper))
    if outside.size:
        i = int(outside[0])
        raise s.error('q_init', f'joint {model.joint_names[i]} at {q_init[i]:g} rad is outside the limits of '
                                f'{model.name} [{model.q_lower[i]:g}, {model.q_upper[i]:g}] rad')
    if on_base is not None:
        if s.has('base'):
            raise s.error('base', 'an arm on a mobile_base is placed by the base; remove base')
        x, y, theta = on_base.start
        T_world_base = on_base.model.mount_pose(x, y, theta)
    else:
        T_world_base = _read_pose(s, 'base', np.eye(4))
    s.done()
    return ArmSetup(key=key, model=model, namespace=namespace, q_init=q_init, T_world_base=T_world_base)


def _read_mobile_base(s: Section) -> MobileBaseSetup:
    model = _in_key(s, 'robot', load_mobile_base, s.get('robot', str, 'xr4000'))
    start = s.vector('start', 3)
    motion_s = s.section('motion', required=False)
    motion: BaseCircle | BaseStill = BaseStill()
    if motion_s is not None:
        kind = motion_s.get('type', str)
        if kind == 'circle':
            motion = BaseCircle(radius=motion_s.get('radius', float, 0.1),
                                period_s=motion_s.get('period_s', float, 30.0),
                                center_direction=motion_s.get('center_direction', float, np.pi / 2.0),
                                heading=motion_s.get('heading', str, 'fixed'),
                                ramp_s=motion_s.get('ramp_s', float, 2.0))
        elif kind != 'still':
            raise motion_s.error('type', f"expected 'circle' or 'still', got {kind!r}")
        motion_s.done()
    s.done()
    return MobileBaseSetup(model=model, start=start, motion=motion)


def _read_mechanism(s: Section, base_dir: pathlib.Path) -> tuple[VirtualMechanism, np.ndarray]:
    task = s.get('task', str, 'joints')
    if s.has('urdf'):
        if s.has('joints'):
            raise s.error('urdf', 'give either joints or urdf, not both')
        mechanism = _in_key(s, 'urdf', VirtualMechanism.from_urdf, str(base_dir / s.get('urdf', str)),
                            s.get('tip_frame', str, 'tip'), task)
    else:
        joints = []
        for j in s.sections('joints'):
            jname = j.get('name', str)
            jtype = j.get('type', str)
            if jtype not in JOINT_TYPES:
                raise j.error('type', f'expected one of {JOINT_TYPES}, got {jtype!r}')
            axis_value = j.get('axis', (str, list))
            if isinstance(axis_value, str):
                if axis_value not in _AXES:
                    raise j.error('axis', f'expected one of {sorted(_AXES)} or [x, y, z], got {axis_value!r}')
                axis = np.array(_AXES[axis_value])
            else:
                axis = j.vector('axis', 3)
            joints.append(_in_key(j, 'type', MechanismJoint, jname, jtype, axis,
                                  pose(j.vector('xyz', 3, np.zeros(3)), j.vector('rpy', 3, np.zeros(3))),
                                  j.get('pitch', float, 0.0), j.get('lower', float, -np.inf),
                                  j.get('upper', float, np.inf)))
            j.done()
        tip = s.section('tip', required=False)
        tip_offset = None
        if tip is not None:
            tip_offset = pose(tip.vector('xyz', 3, np.zeros(3)), tip.vector('rpy', 3, np.zeros(3)))
            tip.done()
        if not joints:
            raise s.error('joints', 'the virtual mechanism needs at least one joint, got none')
        mechanism = _in_key(s, 'joints', VirtualMechanism.from_joints, joints, task, tip_offset)
    q0_init = s.vector('q_init', mechanism.n0, np.zeros(mechanism.n0))
    s.done()
    return mechanism, q0_init


def _read_trajectory(s: Section) -> WoolWinding | PhasedMotion:
    kind = s.get('type', str)
    if kind == 'wool_winding':
        traj = WoolWinding(radius=s.get('radius', float, 0.05), period_s=s.get('period_s', float, 4.0),
                           z_amplitude=s.get('z_amplitude', float, 0.05),
                           z_period_s=s.get('z_period_s', float, 20.0), ramp_s=s.get('ramp_s', float, 1.0),
                           clockwise=s.get('clockwise', bool, False))
    elif kind == 'phased':
        phases = []
        for ph in s.sections('phases'):
            phases.append(Phase(name=ph.get('name', str), duration_s=ph.get('duration_s', float),
                                delta=ph.vector('delta', None, None)))
            ph.done()
        dims = {len(p.delta) for p in phases if p.delta is not None}
        dim = dims.pop() if len(dims) == 1 else None
        if dim is None:
            raise s.error('phases', 'give delta (the same length) in at least one phase; a phase without delta holds')
        phases = [Phase(p.name, p.duration_s, np.zeros(dim) if p.delta is None else p.delta) for p in phases]
        traj = PhasedMotion(tuple(phases))
    else:
        raise s.error('type', f"expected 'wool_winding' or 'phased', got {kind!r}")
    s.done()
    return traj


def _read_controller(s: Section, vr: VirtualRobot) -> ControllerSettings:
    rate_hz = s.get('rate_hz', float, 500.0)
    priority = s.get('priority', str, 'extended')
    g = s.section('gains', required=False)
    try:
        gains = Gains() if g is None else Gains(task_kp=g.get('task_kp', float, Gains.task_kp),
                                                closure_kp=g.get('closure_kp', float, Gains.closure_kp),
                                                closure_ko=g.get('closure_ko', float, Gains.closure_ko))
    except ConfigError as exc:        # 'gains.<name>: <why>' from Gains itself: name the file too
        if g is None or not str(exc).startswith('gains.'):
            raise
        name, _, why = str(exc).partition(': ')
        raise s.error(name, why) from None
    if g is not None:
        g.done()
    d = s.section('damping', required=False)
    damping = DampingSettings() if d is None else DampingSettings(
        sigma_threshold=d.get('sigma_threshold', float, DampingSettings.sigma_threshold),
        damping_max=d.get('damping_max', float, DampingSettings.damping_max))
    if d is not None:
        d.done()
    n = s.section('nullspace', required=False)
    nullspace = NullSpaceSettings() if n is None else NullSpaceSettings(
        rest_gain=n.get('rest_gain', float, NullSpaceSettings.rest_gain),
        limit_gain=n.get('limit_gain', float, NullSpaceSettings.limit_gain))
    if n is not None:
        n.done()
    w = s.section('weights', required=False)
    weights = np.ones(vr.p)
    if w is not None:
        for key, sl, n_part in (('arm1', vr.s1, vr.n1), ('mechanism', vr.s0, vr.n0), ('arm2', vr.s2, vr.n2)):
            if not w.has(key):
                continue
            value = w.get(key, (float, list))
            part = w.vector(key, n_part) if isinstance(value, list) else np.full(n_part, float(value))
            if not np.all(part > 0.0):
                raise w.error(key, f'weights must be > 0, got {part.tolist()}')
            weights[sl] = part
        w.done()
    margin = s.get('limit_margin', float, 0.1)
    s.done()
    settings = ControllerSettings(rate_hz=rate_hz, priority=priority, gains=gains, damping=damping,
                                  nullspace=nullspace, weights=weights, limit_margin=margin)
    for key, message in settings.problems(vr):
        raise s.error(key, message)
    return settings
