"""Robot models from the project's URDFs, with Pinocchio.

An arm gives the pose and Jacobian of its flange in its own base frame (the virtual robot chains
them); the mobile base gives the world pose of the arm mount from odometry. numpy and pinocchio
only: no ROS here.
"""

from __future__ import annotations

import pathlib
import xml.etree.ElementTree as ET

import numpy as np
from numpy.typing import ArrayLike
import pinocchio as pin

from vm_description.errors import ConfigError, ConfigurationError
from vm_description.paths import robots_dir

__all__ = [
    'ROBOTS_DIR', 'KNOWN_ARMS', 'KNOWN_BASES', 'ArmModel', 'MobileBaseModel', 'load_arm',
    'load_mobile_base',
]


ROBOTS_DIR = robots_dir()  # read once at import; see vm_description.paths
KNOWN_ARMS = {'lwr4': 'lwr4.urdf', 'pa10': 'pa10_7c.urdf', 'pa10_set_b': 'pa10_7c_set_b.urdf'}
KNOWN_BASES = {'xr4000': 'xr4000.urdf'}

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


class ArmModel:
    """A serial arm from a URDF, flange pose and Jacobian in the arm's own base frame.

    The URDF root link is the base frame (Pinocchio's world). One pin.Data per instance: use one
    ArmModel per thread.
    """

    def __init__(self, model: pin.Model, name: str, source: str = '', flange_frame: str = 'flange',
                 urdf: pathlib.Path | None = None) -> None:
        """``urdf``: the file the model came from, for its visuals (:meth:`visual_model`).

        Raises: ConfigError if the model has no ``flange_frame``, a joint that is not 1-DOF, or unbounded limits.
        """
        source = source or name
        if not model.existFrame(flange_frame):
            raise ConfigError(f'{source}: no frame {flange_frame!r} (frames: {[f.name for f in model.frames]})')
        if model.nq != model.nv or model.njoints - 1 != model.nq:
            raise ConfigError(f'{source}: expected 1-DOF joints only (nq == nv == joints), '
                              f'got nq {model.nq}, nv {model.nv}, {model.njoints - 1} joints')
        limits = (model.lowerPositionLimit, model.upperPositionLimit, model.velocityLimit, model.effortLimit)
        joint_names = list(model.names)[1:]
        unbounded = [n for i, n in enumerate(joint_names) if not all(np.isfinite(v[i]) for v in limits)]
        if unbounded:
            raise ConfigError(f'{source}: joints without finite position/velocity/effort limits: {unbounded}')
        self.name = name
        self.model = model
        self.urdf = urdf
        self.data = model.createData()
        self.nq: int = model.nq
        self.joint_names: list[str] = joint_names
        self.q_lower = _frozen(model.lowerPositionLimit)  # [rad]
        self.q_upper = _frozen(model.upperPositionLimit)  # [rad]
        self.dq_max = _frozen(model.velocityLimit)  # [rad/s]
        self.tau_max = _frozen(model.effortLimit)  # [Nm]
        self.flange_frame = flange_frame
        self._flange_id = model.getFrameId(flange_frame)

    def check_q(self, q: ArrayLike, name: str = 'q') -> np.ndarray:
        """A float64 (nq,) copy of ``q``.

        Raises: ConfigurationError on a wrong shape or a NaN/inf entry.
        """
        try:
            q_arr = np.array(q, dtype=np.float64)
        except (TypeError, ValueError) as err:
            raise ConfigurationError(name, f'expected {self.nq} numbers for {self.name}, got {q!r} ({err})') from err
        if q_arr.shape != (self.nq,):
            raise ConfigurationError(name, f'expected shape ({self.nq},) for {self.name}, got {q_arr.shape}')
        bad = np.flatnonzero(~np.isfinite(q_arr))
        if bad.size:
            raise ConfigurationError(name, f'expected finite values, got {q_arr[bad].tolist()} at index {bad.tolist()}')
        return q_arr

    def fk(self, q: ArrayLike) -> np.ndarray:
        """(4, 4) pose of the flange in the base frame, T_base_flange. Raises: ConfigurationError."""
        q = self.check_q(q)
        pin.forwardKinematics(self.model, self.data, q)
        return pin.updateFramePlacement(self.model, self.data, self._flange_id).homogeneous

    def jacobian(self, q: ArrayLike) -> np.ndarray:
        """(6, nq) flange Jacobian in the base frame (LOCAL_WORLD_ALIGNED, base = world).

        Rows 0-2: linear velocity of the flange origin [m/s per rad/s]; rows 3-5: angular velocity
        [rad/s per rad/s]. Raises: ConfigurationError.
        """
        q = self.check_q(q)
        return pin.computeFrameJacobian(self.model, self.data, q, self._flange_id, _LWA)

    def fk_jacobian(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(T_base_flange, J) as fk() and jacobian(), from one kinematics pass and without validation.

        For the control loop: ``q`` must already be a finite float64 (nq,) array (see check_q).
        Median 1.2 µs per call, LWR and PA10 alike (timeit, 31 x 5000 calls, pin 4.1; fk() and
        jacobian() take 2.7 µs each). computeFrameJacobian alone, which also sets the frame pose,
        measured slower (1.5 µs).
        """
        pin.computeJointJacobians(self.model, self.data, q)
        T_base_flange = pin.updateFramePlacement(self.model, self.data, self._flange_id).homogeneous
        return T_base_flange, pin.getFrameJacobian(self.model, self.data, self._flange_id, _LWA)

    def visual_model(self) -> pin.GeometryModel:
        """The URDF's <visual> shapes (cylinders, boxes) on this model's joints, for viewers."""
        return _visuals(self.model, self.urdf, self.name)

    def random_q(self, rng: np.random.Generator, margin: float = 0.0) -> np.ndarray:
        """Uniform sample within the position limits shrunk by ``margin`` [rad] at both ends.

        Raises: ConfigurationError if ``margin`` is negative or leaves an empty range.
        """
        lower, upper = self.q_lower + margin, self.q_upper - margin
        if margin < 0.0 or np.any(lower > upper):
            half_range = float(np.min(self.q_upper - self.q_lower) / 2)
            raise ConfigurationError('margin', f'expected 0 <= margin <= {half_range:.4f} rad, got {margin}')
        return rng.uniform(lower, upper)


class MobileBaseModel:
    """The XR4000 as a planar base: world pose of the arm mount from odometry (x, y, theta).

    The planar joint sits at the world origin, so (x, y, theta) is the pose of the base frame in
    the world. One pin.Data per instance: use one per thread.
    """

    def __init__(self, model: pin.Model, name: str, source: str = '', mount_frame: str = 'arm_mount',
                 urdf: pathlib.Path | None = None) -> None:
        """``urdf``: the file the model came from, for its visuals (:meth:`visual_model`).

        Raises: ConfigError unless the model is one planar joint at the origin carrying ``mount_frame``.
        """
        source = source or name
        if model.njoints != 2 or model.joints[1].shortname() != 'JointModelPlanar':
            raise ConfigError(f'{source}: expected exactly one planar joint, got {list(model.names)[1:]}')
        if not model.jointPlacements[1].isIdentity():
            raise ConfigError(f'{source}: the planar joint must sit at the world origin, '
                              f'got\n{model.jointPlacements[1]}')
        if not model.existFrame(mount_frame):
            raise ConfigError(f'{source}: no frame {mount_frame!r} (frames: {[f.name for f in model.frames]})')
        xy_limits = np.concatenate([model.lowerPositionLimit[:2], model.upperPositionLimit[:2]])
        if not np.all(np.isfinite(xy_limits)):
            raise ConfigError(f'{source}: the planar joint needs finite x, y limits: <limit lower= upper= velocity=>')
        self.name = name
        self.model = model
        self.urdf = urdf
        self.data = model.createData()
        self.mount_frame = mount_frame
        self._mount_id = model.getFrameId(mount_frame)
        pin.framesForwardKinematics(model, self.data, pin.neutral(model))
        self.T_base_mount = _frozen(self.data.oMi[1].actInv(self.data.oMf[self._mount_id]).homogeneous)

    @staticmethod
    def q_from_xytheta(x: float, y: float, theta: float) -> np.ndarray:
        """Pinocchio planar configuration (x, y, cos theta, sin theta) from x, y [m], theta [rad].

        Raises: ConfigurationError on a NaN/inf.
        """
        if not np.all(np.isfinite((x, y, theta))):
            raise ConfigurationError('xytheta', f'expected finite values, got ({x}, {y}, {theta})')
        return np.array([x, y, np.cos(theta), np.sin(theta)])

    @staticmethod
    def xytheta_from_q(q: np.ndarray) -> tuple[float, float, float]:
        """Inverse of q_from_xytheta: x, y [m], theta [rad] in (-pi, pi]."""
        return float(q[0]), float(q[1]), float(np.arctan2(q[3], q[2]))

    def visual_model(self) -> pin.GeometryModel:
        """The URDF's <visual> shapes on the planar joint, for viewers."""
        return _visuals(self.model, self.urdf, self.name)

    def mount_pose(self, x: float, y: float, theta: float) -> np.ndarray:
        """(4, 4) pose of the arm mount in the world, T_world_mount, from odometry x, y [m], theta [rad]."""
        q = self.q_from_xytheta(x, y, theta)
        pin.forwardKinematics(self.model, self.data, q)
        return pin.updateFramePlacement(self.model, self.data, self._mount_id).homogeneous


def load_arm(spec: str) -> ArmModel:
    """An arm by key of KNOWN_ARMS (name = key) or by path to a URDF file (name = file stem).

    Raises: ConfigError for an unknown key, a missing file or a URDF that Pinocchio cannot parse.
    """
    path = _resolve(spec, KNOWN_ARMS, 'arm')
    model, _ = _parse_urdf(path)
    return ArmModel(model, spec if spec in KNOWN_ARMS else path.stem, source=str(path), urdf=path)


def load_mobile_base(spec: str = 'xr4000') -> MobileBaseModel:
    """The mobile base by key of KNOWN_BASES or path to a URDF with one planar joint.

    Pinocchio's URDF parser drops planar limits; they are read from the URDF's <limit> here
    (x and y bounds, one velocity for all three) so pin.randomConfiguration works.
    Raises: ConfigError as load_arm, and unless the URDF is one planar joint with limits carrying 'arm_mount'.
    """
    path = _resolve(spec, KNOWN_BASES, 'mobile base')
    model, root = _parse_urdf(path)
    limit = root.find("joint[@type='planar']/limit")
    if limit is not None:
        try:
            lower, upper, velocity = (float(limit.attrib[k]) for k in ('lower', 'upper', 'velocity'))
        except (KeyError, ValueError) as err:
            raise ConfigError(f'{path}: planar <limit> needs numbers lower, upper, velocity ({err!r})') from err
        q_lower, q_upper, v_max = model.lowerPositionLimit, model.upperPositionLimit, model.velocityLimit
        q_lower[:2], q_upper[:2], v_max[:] = lower, upper, velocity
        model.lowerPositionLimit, model.upperPositionLimit, model.velocityLimit = q_lower, q_upper, v_max
    return MobileBaseModel(model, spec if spec in KNOWN_BASES else path.stem, source=str(path), urdf=path)


def _resolve(spec: str, known: dict[str, str], kind: str) -> pathlib.Path:
    """A known key to its file in ROBOTS_DIR; anything that looks like a path to itself."""
    if spec in known:
        return ROBOTS_DIR / known[spec]
    path = pathlib.Path(spec).expanduser()
    if path.suffix == '.urdf' or path.parent != pathlib.Path('.') or path.exists():
        return path
    raise ConfigError(f'unknown {kind} {spec!r}: known are {sorted(known)}, or give a path to a .urdf file')


def _parse_urdf(path: pathlib.Path) -> tuple[pin.Model, ET.Element]:
    """Pinocchio model and XML root of a URDF; the XML check first, since Pinocchio's own message gives no reason."""
    if not path.is_file():
        raise ConfigError(f'{path}: no such URDF file')
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as err:
        raise ConfigError(f'{path}: not well-formed XML: {err}') from err
    try:
        model = pin.buildModelFromUrdf(str(path))
    except (ValueError, RuntimeError) as err:
        raise ConfigError(f'{path}: pinocchio cannot build a model (urdfdom prints details on stderr): {err}') from err
    return model, root


def _visuals(model: pin.Model, urdf: pathlib.Path | None, name: str) -> pin.GeometryModel:
    """Pinocchio's visual GeometryModel of ``urdf`` on ``model``; empty for a model built in code."""
    if urdf is None:
        return pin.GeometryModel()
    try:
        return pin.buildGeomFromUrdf(model, str(urdf), pin.GeometryType.VISUAL)
    except (ValueError, RuntimeError) as err:
        raise ConfigError(f'{urdf}: pinocchio cannot read the visuals of {name}: {err}') from err


def _frozen(a: np.ndarray) -> np.ndarray:
    """A read-only float64 copy: limits and fixed transforms must not be changed in place."""
    a = np.array(a, dtype=np.float64)
    a.setflags(write=False)
    return a
