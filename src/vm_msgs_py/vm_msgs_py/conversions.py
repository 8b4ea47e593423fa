"""Messages <-> numpy arrays and rigid transforms, for nodes that run the math on arrays.

Inbound (message -> arrays) functions feed a controller: they raise NonFiniteError on NaN/inf
instead of returning it, and return fresh arrays (never views into a message buffer). Outbound
(arrays -> message) functions check finiteness too, unless ``check_finite=False`` (e.g. a
monitoring value that is legitimately NaN). Quaternions are (x, y, z, w) as in geometry_msgs;
they are normalised on the way in, zero or non-finite ones are rejected. Transforms are 4x4
homogeneous matrices; where one is accepted a ``pinocchio.SE3`` is accepted too. Times are int
nanoseconds. Everything here runs at the control rate, so the common paths avoid copies and
per-call allocation beyond the result (see test_conversions for the measured cost).
"""

from __future__ import annotations

import array
import math
from functools import lru_cache
from typing import Any, Optional, Sequence, Union

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import (Point, Pose, PoseStamped, Quaternion, Transform, TransformStamped,
                               Twist, Vector3, Wrench)
from nav_msgs.msg import Odometry
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from .errors import (ConversionError, InvalidQuaternionError, InvalidTransformError,
                     MissingJointsError, NonFiniteError, ShapeError, StampRangeError)

ArrayLike = Union[np.ndarray, Sequence[float]]
Matrix4 = Any  # a 4x4 np.ndarray or a pinocchio.SE3 (anything with .homogeneous)
_ROT_TOL = 1e-6  # max |R^T R - I| accepted as a rotation [1]
_NS = 1_000_000_000


# ---- time ----

def stamp_to_ns(stamp: Time) -> int:
    """builtin_interfaces/Time -> int nanoseconds."""
    return stamp.sec * _NS + stamp.nanosec


def ns_to_stamp(stamp_ns: int) -> Time:
    """int nanoseconds -> Time, nanosec in [0, 1e9). Raises: StampRangeError."""
    sec, nanosec = divmod(int(stamp_ns), _NS)
    if not -2**31 <= sec < 2**31:
        raise StampRangeError(stamp_ns)
    return Time(sec=sec, nanosec=nanosec)


# ---- JointState ----

@lru_cache(maxsize=256)
def _joint_order(msg_names: tuple[str, ...], joint_names: tuple[str, ...]) -> Optional[np.ndarray]:
    """Indices of ``joint_names`` in ``msg_names``; None when they are equal (no reorder)."""
    if msg_names == joint_names:
        return None
    if len(set(msg_names)) != len(msg_names):
        raise ConversionError('JointState.name', f'duplicate joint names in {list(msg_names)}')
    index = {name: i for i, name in enumerate(msg_names)}
    missing = [n for n in joint_names if n not in index]
    if missing:
        raise MissingJointsError(missing, msg_names)
    return np.array([index[n] for n in joint_names], dtype=np.intp)


def _pick(values: array.array, order: Optional[np.ndarray], n_msg: int, field: str,
          required: bool, n_out: int) -> Optional[np.ndarray]:
    """One JointState field as a fresh float64 array in the caller's order; None if empty."""
    if len(values) == 0:
        if required:
            raise ShapeError(f'JointState.{field}', f'{n_out} values', 'an empty array')
        return None
    if len(values) != n_msg:
        raise ShapeError(f'JointState.{field}', f'{n_msg} values (one per name)', len(values))
    out = (np.array(values, dtype=np.float64) if order is None
           else np.asarray(values, dtype=np.float64)[order])
    if not math.isfinite(sum(values)) and not np.isfinite(out).all():
        # The sum is a cheap screen over the whole message; only joints asked for are judged.
        raise NonFiniteError(f'JointState.{field}', out)
    return out


OptArray = Optional[np.ndarray]


def joint_state_to_arrays(msg: JointState, joint_names: Sequence[str],
                          required: Sequence[str] = ('position',)
                          ) -> tuple[OptArray, OptArray, OptArray]:
    """(q [rad], dq [rad/s], tau [Nm]) of ``joint_names``, reordered from the message by name.

    An empty field (JointState allows empty velocity/effort) gives None, never zeros: a zero
    velocity that was never measured must not look like a measurement. Fields named in
    ``required`` ('position', 'velocity', 'effort') must be present.

    Raises: MissingJointsError (joints absent from msg.name), ShapeError (field length differs
    from msg.name, or a required field is empty), NonFiniteError (NaN/inf in a requested joint).
    """
    names = tuple(msg.name)
    order = _joint_order(names, tuple(joint_names))
    n_msg, n_out = len(names), len(joint_names)
    return (_pick(msg.position, order, n_msg, 'position', 'position' in required, n_out),
            _pick(msg.velocity, order, n_msg, 'velocity', 'velocity' in required, n_out),
            _pick(msg.effort, order, n_msg, 'effort', 'effort' in required, n_out))


def _as_double_array(values: ArrayLike, what: str, n: int, check_finite: bool) -> array.array:
    a = np.ascontiguousarray(values, dtype=np.float64)
    if a.shape != (n,):
        raise ShapeError(what, f'shape ({n},)', a.shape)
    if check_finite and not (math.isfinite(a.sum()) or np.isfinite(a).all()):
        raise NonFiniteError(what, a)
    return array.array('d', a.tobytes())


def arrays_to_joint_state(names: Sequence[str], q: Optional[ArrayLike] = None,
                          dq: Optional[ArrayLike] = None, tau: Optional[ArrayLike] = None,
                          stamp_ns: Optional[int] = None, frame_id: str = '',
                          check_finite: bool = True) -> JointState:
    """A JointState of ``names``; a field left None stays empty. ``stamp_ns`` None -> stamp 0.

    Raises: ShapeError (length differs from names), NonFiniteError.
    """
    msg = JointState()
    msg.name = list(names)
    n = len(msg.name)
    if q is not None:
        msg.position = _as_double_array(q, 'q', n, check_finite)
    if dq is not None:
        msg.velocity = _as_double_array(dq, 'dq', n, check_finite)
    if tau is not None:
        msg.effort = _as_double_array(tau, 'tau', n, check_finite)
    if stamp_ns is not None:
        msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.header.frame_id = frame_id
    return msg


# ---- Float64MultiArray ----

def float64_array_to_msg(a: ArrayLike, labels: Sequence[str] = (),
                         check_finite: bool = True) -> Float64MultiArray:
    """A 1-D or 2-D (row-major) array as Float64MultiArray with its layout filled in.

    dim[i].size is the extent of axis i, dim[i].stride the number of elements it spans
    (std_msgs/MultiArrayLayout), data_offset 0. Raises: ShapeError, NonFiniteError.
    """
    x = np.ascontiguousarray(a, dtype=np.float64)
    if x.ndim not in (1, 2):
        raise ShapeError('Float64MultiArray data', '1-D or 2-D array', f'{x.ndim}-D')
    if check_finite and not (math.isfinite(x.sum()) or np.isfinite(x).all()):
        raise NonFiniteError('Float64MultiArray data', x)
    labels = tuple(labels) + ('',) * (x.ndim - len(labels))
    msg = Float64MultiArray()
    strides = [math.prod(x.shape[i:]) for i in range(x.ndim)]
    msg.layout.dim = [MultiArrayDimension(label=labels[i], size=x.shape[i], stride=strides[i])
                      for i in range(x.ndim)]
    msg.data = array.array('d', x.tobytes())
    return msg


def msg_to_float64_array(msg: Float64MultiArray, check_finite: bool = True) -> np.ndarray:
    """Float64MultiArray -> fresh array shaped by its layout (1-D if it has no dims).

    Honours data_offset and a row stride larger than the row (padding). Raises: ShapeError
    (more than 2 dims, or a layout that does not fit the data), NonFiniteError.
    """
    data = np.frombuffer(msg.data, dtype=np.float64) if len(msg.data) else np.empty(0)
    offset = msg.layout.data_offset
    dims = msg.layout.dim
    if len(dims) > 2:
        raise ShapeError('Float64MultiArray layout', '0, 1 or 2 dims', len(dims))
    if not dims:
        out = data[offset:].copy()
    elif len(dims) == 1:
        size = dims[0].size
        if offset + size > len(data):
            raise ShapeError('Float64MultiArray layout', f'{offset} + {size} elements', len(data))
        out = data[offset:offset + size].copy()
    else:
        rows, cols, row_stride = dims[0].size, dims[1].size, dims[1].stride
        need = offset + (rows - 1) * row_stride + cols if rows else offset
        if row_stride < cols or need > len(data):
            raise ShapeError('Float64MultiArray layout',
                             f'{rows}x{cols} with row stride {row_stride} from offset {offset}',
                             f'{len(data)} elements')
        out = np.empty((rows, cols))
        for i in range(rows):
            start = offset + i * row_stride
            out[i] = data[start:start + cols]
    if check_finite and out.size and not np.isfinite(out).all():
        raise NonFiniteError('Float64MultiArray data', out)
    return out


# ---- rotations ----

def status_numbers(text: Optional[str], n: Optional[int] = None) -> Optional[np.ndarray]:
    """The numbers of a DiagnosticStatus value written as a list ('0.1 0.2 ...', as the FRI bridge
    writes ``stiffness`` and ``commanded_position``): finite float64, ``n`` of them when given; None
    when the text is not that."""
    try:
        values = np.array([float(v) for v in (text or '').split()])
    except ValueError:
        return None
    if values.size == 0 or (n is not None and values.shape != (n,)) or not np.isfinite(values).all():
        return None
    return values


def quaternion_to_rotation(x: float, y: float, z: float, w: float,
                           what: str = 'quaternion') -> np.ndarray:
    """Rotation matrix of the quaternion (x, y, z, w), normalised first.

    Raises: InvalidQuaternionError (zero norm or non-finite).
    """
    n2 = x * x + y * y + z * z + w * w
    if not (math.isfinite(n2) and n2 > 1e-12):
        raise InvalidQuaternionError(what, (x, y, z, w))
    s = 2.0 / n2
    xx, yy, zz = s * x * x, s * y * y, s * z * z
    xy, xz, yz = s * x * y, s * x * z, s * y * z
    wx, wy, wz = s * w * x, s * w * y, s * w * z
    return np.array([[1.0 - yy - zz, xy - wz, xz + wy],
                     [xy + wz, 1.0 - xx - zz, yz - wx],
                     [xz - wy, yz + wx, 1.0 - xx - yy]])


def quaternion_yaw(q: Quaternion) -> float:
    """Heading [rad] of geometry_msgs/Quaternion ``q`` about z: atan2(R[1,0], R[0,0]) of its rotation,
    the angle of a planar base. Any non-zero norm (the scale cancels); NaN in, NaN out: for reading
    recorded odometry as it was, checks are the caller's (odometry_to_matrix_twist raises)."""
    x, y, z, w = q.x, q.y, q.z, q.w
    return math.atan2(2.0 * (w * z + x * y), w * w + x * x - y * y - z * z)


def rotation_to_quaternion(R: Any) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a rotation matrix (3x3, or 4x4 whose block it reads), unit norm, w >= 0.

    Shepperd's method: picks the largest of w, x, y, z to divide by, stable for every rotation.
    """
    rows = R.tolist() if isinstance(R, np.ndarray) else R
    m00, m01, m02 = rows[0][:3]
    m10, m11, m12 = rows[1][:3]
    m20, m21, m22 = rows[2][:3]
    tr = m00 + m11 + m22
    if tr > max(m00, m11, m22):
        w = math.sqrt(1.0 + tr) * 0.5
        f = 0.25 / w
        x, y, z = (m21 - m12) * f, (m02 - m20) * f, (m10 - m01) * f
    elif m00 >= m11 and m00 >= m22:
        x = math.sqrt(1.0 + m00 - m11 - m22) * 0.5
        f = 0.25 / x
        w, y, z = (m21 - m12) * f, (m01 + m10) * f, (m02 + m20) * f
    elif m11 >= m22:
        y = math.sqrt(1.0 + m11 - m00 - m22) * 0.5
        f = 0.25 / y
        w, x, z = (m02 - m20) * f, (m01 + m10) * f, (m12 + m21) * f
    else:
        z = math.sqrt(1.0 + m22 - m00 - m11) * 0.5
        f = 0.25 / z
        w, x, y = (m10 - m01) * f, (m02 + m20) * f, (m12 + m21) * f
    n = math.sqrt(x * x + y * y + z * z + w * w)
    if w < 0.0:
        n = -n
    return (float(x / n), float(y / n), float(z / n), float(w / n))


def _checked_matrix(T: Matrix4, what: str) -> list[list[float]]:
    """``T`` (4x4 or pinocchio.SE3) as validated rows of Python floats: finite, rigid, det +1."""
    M = np.asarray(T.homogeneous if hasattr(T, 'homogeneous') else T, dtype=np.float64)
    if M.shape != (4, 4):
        raise ShapeError(what, 'a 4x4 matrix', M.shape)
    rows = M.tolist()
    if not _finite(*rows[0], *rows[1], *rows[2], *rows[3]):
        raise NonFiniteError(what, M)
    if rows[3] != [0.0, 0.0, 0.0, 1.0]:
        raise InvalidTransformError(what, f'last row {rows[3]} != [0, 0, 0, 1]')
    r0, r1, r2 = rows[0][:3], rows[1][:3], rows[2][:3]
    err = max(abs(_dot(r0, r0) - 1.0), abs(_dot(r1, r1) - 1.0), abs(_dot(r2, r2) - 1.0),
              abs(_dot(r0, r1)), abs(_dot(r0, r2)), abs(_dot(r1, r2)))
    det = (r0[0] * (r1[1] * r2[2] - r1[2] * r2[1]) - r0[1] * (r1[0] * r2[2] - r1[2] * r2[0])
           + r0[2] * (r1[0] * r2[1] - r1[1] * r2[0]))
    if err > _ROT_TOL or det < 0.0:
        raise InvalidTransformError(
            what, f'rotation not orthonormal with det +1 (|R Rt - I| = {err:.2e}, '
            f'det = {det:.3f})')
    return rows


def _dot(a: Sequence[float], b: Sequence[float]) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _finite(*values: float) -> bool:
    """True if all are finite; the sum screens in one step, the loop only confirms (overflow)."""
    return math.isfinite(sum(values)) or all(map(math.isfinite, values))


def _matrix(px: float, py: float, pz: float, q: Quaternion, what: str) -> np.ndarray:
    if not _finite(px, py, pz):
        raise NonFiniteError(f'{what}.position', (px, py, pz))
    M = np.eye(4)
    M[:3, :3] = quaternion_to_rotation(q.x, q.y, q.z, q.w, f'{what}.orientation')
    M[0, 3], M[1, 3], M[2, 3] = px, py, pz
    return M


# ---- Pose / Transform (and their stamped forms) ----

def pose_to_matrix(msg: Pose) -> np.ndarray:
    """geometry_msgs/Pose -> 4x4. Raises: NonFiniteError, InvalidQuaternionError."""
    p = msg.position
    return _matrix(p.x, p.y, p.z, msg.orientation, 'Pose')


def matrix_to_pose(T: Matrix4) -> Pose:
    """4x4 (or pinocchio.SE3) -> Pose. Raises: InvalidTransformError, NonFiniteError."""
    M = _checked_matrix(T, 'T')
    x, y, z, w = rotation_to_quaternion(M)
    return Pose(position=Point(x=M[0][3], y=M[1][3], z=M[2][3]),
                orientation=Quaternion(x=x, y=y, z=z, w=w))


def transform_to_matrix(msg: Transform) -> np.ndarray:
    """geometry_msgs/Transform -> 4x4. Raises: NonFiniteError, InvalidQuaternionError."""
    t = msg.translation
    return _matrix(t.x, t.y, t.z, msg.rotation, 'Transform')


def matrix_to_transform(T: Matrix4) -> Transform:
    """4x4 (or pinocchio.SE3) -> geometry_msgs/Transform."""
    M = _checked_matrix(T, 'T')
    x, y, z, w = rotation_to_quaternion(M)
    return Transform(translation=Vector3(x=M[0][3], y=M[1][3], z=M[2][3]),
                     rotation=Quaternion(x=x, y=y, z=z, w=w))


def pose_stamped_to_matrix(msg: PoseStamped) -> tuple[np.ndarray, str, int]:
    """PoseStamped -> (4x4 pose in frame_id, frame_id, stamp_ns)."""
    return pose_to_matrix(msg.pose), msg.header.frame_id, stamp_to_ns(msg.header.stamp)


def matrix_to_pose_stamped(T: Matrix4, frame_id: str, stamp_ns: int = 0) -> PoseStamped:
    """4x4 pose expressed in ``frame_id`` -> PoseStamped."""
    msg = PoseStamped(pose=matrix_to_pose(T))
    msg.header.frame_id = frame_id
    msg.header.stamp = ns_to_stamp(stamp_ns)
    return msg


def transform_stamped_to_matrix(msg: TransformStamped) -> tuple[np.ndarray, str, str, int]:
    """TransformStamped -> (T_frame_child 4x4, frame_id, child_frame_id, stamp_ns)."""
    return (transform_to_matrix(msg.transform), msg.header.frame_id, msg.child_frame_id,
            stamp_to_ns(msg.header.stamp))


def matrix_to_transform_stamped(T: Matrix4, frame_id: str, child_frame_id: str,
                                stamp_ns: int = 0) -> TransformStamped:
    """T_frame_child -> TransformStamped (as a tf broadcaster would send it)."""
    msg = TransformStamped(transform=matrix_to_transform(T), child_frame_id=child_frame_id)
    msg.header.frame_id = frame_id
    msg.header.stamp = ns_to_stamp(stamp_ns)
    return msg


# ---- pinocchio.SE3 ----

def to_se3(msg: Union[Pose, Transform, PoseStamped, TransformStamped]) -> Any:
    """A pose or transform message (stamped or not) as pinocchio.SE3 (header dropped)."""
    import pinocchio as pin
    if isinstance(msg, PoseStamped):
        msg = msg.pose
    elif isinstance(msg, TransformStamped):
        msg = msg.transform
    if isinstance(msg, Pose):
        M = pose_to_matrix(msg)
    elif isinstance(msg, Transform):
        M = transform_to_matrix(msg)
    else:
        raise ConversionError('msg', 'expected Pose or Transform (stamped or not), got '
                              f'{type(msg).__name__}')
    return pin.SE3(M[:3, :3], M[:3, 3])


def from_se3(M: Any, msg_type: type = Pose) -> Union[Pose, Transform]:
    """pinocchio.SE3 -> Pose (default) or Transform (``msg_type=Transform``)."""
    if msg_type is Pose:
        return matrix_to_pose(M)
    if msg_type is Transform:
        return matrix_to_transform(M)
    raise ConversionError('msg_type', f'expected Pose or Transform, got {msg_type!r}')


# ---- Twist / Wrench / Odometry ----

def _vec6(a: Vector3, b: Vector3, what: str) -> np.ndarray:
    values = (a.x, a.y, a.z, b.x, b.y, b.z)
    if not _finite(*values):
        raise NonFiniteError(what, values)
    return np.array(values)


def _split6(v: ArrayLike, what: str, check_finite: bool) -> tuple[Vector3, Vector3]:
    a = np.asarray(v, dtype=np.float64)
    if a.shape != (6,):
        raise ShapeError(what, 'shape (6,)', a.shape)
    if check_finite and not np.isfinite(a).all():
        raise NonFiniteError(what, a)
    x = a.tolist()
    return Vector3(x=x[0], y=x[1], z=x[2]), Vector3(x=x[3], y=x[4], z=x[5])


def twist_to_array(msg: Twist) -> np.ndarray:
    """Twist -> [vx, vy, vz, wx, wy, wz] [m/s, rad/s] (linear first, as pinocchio.Motion)."""
    return _vec6(msg.linear, msg.angular, 'Twist')


def array_to_twist(v: ArrayLike, check_finite: bool = True) -> Twist:
    """[vx, vy, vz, wx, wy, wz] [m/s, rad/s] -> Twist."""
    linear, angular = _split6(v, 'twist', check_finite)
    return Twist(linear=linear, angular=angular)


def wrench_to_array(msg: Wrench) -> np.ndarray:
    """Wrench -> [fx, fy, fz, tx, ty, tz] [N, Nm] (force first, as pinocchio.Force)."""
    return _vec6(msg.force, msg.torque, 'Wrench')


def array_to_wrench(w: ArrayLike, check_finite: bool = True) -> Wrench:
    """[fx, fy, fz, tx, ty, tz] [N, Nm] -> Wrench."""
    force, torque = _split6(w, 'wrench', check_finite)
    return Wrench(force=force, torque=torque)


def odometry_to_matrix_twist(msg: Odometry) -> tuple[np.ndarray, np.ndarray]:
    """Odometry -> (T_frame_child 4x4, twist [m/s, rad/s] in child_frame_id); no covariances."""
    return pose_to_matrix(msg.pose.pose), twist_to_array(msg.twist.twist)


def odometry_to_se3_twist(msg: Odometry) -> tuple[Any, np.ndarray]:
    """Odometry -> (pinocchio.SE3 T_frame_child, twist [m/s, rad/s] in child_frame_id)."""
    import pinocchio as pin
    M, twist = odometry_to_matrix_twist(msg)
    return pin.SE3(M[:3, :3], M[:3, 3]), twist


def se3_twist_to_odometry(T: Matrix4, twist: ArrayLike, frame_id: str, child_frame_id: str,
                          stamp_ns: int = 0) -> Odometry:
    """(T_frame_child as 4x4 or SE3, twist in child frame) -> Odometry; covariances stay zero."""
    msg = Odometry(child_frame_id=child_frame_id)
    msg.header.frame_id = frame_id
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.pose.pose = matrix_to_pose(T)
    msg.twist.twist = array_to_twist(twist)
    return msg
