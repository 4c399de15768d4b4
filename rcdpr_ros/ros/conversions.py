r"""The one place where ROS messages become numpy arrays and back.

Every node of rcdpr_ros converts its inputs here, calls :mod:`rcdpr_ros.core` with arrays, and
converts the results back here. Conversions validate what they read and raise
:class:`ConversionError` (an :class:`~rcdpr_ros.core.errors.InputError`) whose message names the
message field and the offending value, so a node can log it and publish a diagnostic.

Conventions (SI units; see ``msg_docs/`` for the topic contract)
---------------------------------------------------------------
* ``sensor_msgs/JointState``: entries are matched **by name**; arrays come back in the order the
  caller asks for (the robot's ``joint_names``). Positions are slider coordinates and cable lengths
  (m), velocities their rates (m/s), efforts the slider force and cable tension (N).
* ``geometry_msgs/PoseStamped`` <-> ``(x, y, phi)``: the plane is z = 0 of ``frame_id``; ``phi`` is the
  rotation about z, ``q = (0, 0, sin(phi/2), cos(phi/2))``.
* ``geometry_msgs/WrenchStamped`` <-> ``(f_x, f_y, m_z)`` (N, N, N m) and the frame it is expressed in.
* ``geometry_msgs/TwistStamped`` <-> ``(v_x, v_y, omega)`` (m/s, m/s, rad/s): ``linear.x``, ``linear.y``,
  ``angular.z``; the other components are 0.
* Spatial (6-DOF) robots use the ``*6`` functions: ``PoseStamped`` <-> ``(x, y, z, rx, ry, rz)`` (m, rotation
  vector in rad; the full quaternion, ``w >= 0`` on output), ``WrenchStamped`` <-> ``(f_x, f_y, f_z, m_x,
  m_y, m_z)`` (all six fields; N, N m about the platform origin), ``TwistStamped`` <-> ``(v, w)`` (velocity
  of the platform origin and angular velocity, m/s and rad/s). :func:`robot_markers` draws a spatial
  robot (frame box, rails, cables coloured by tension, platform) as a ``MarkerArray``.
* Labelled vectors (``std_msgs/Float64MultiArray``, e.g. ``aws_summary``): one ``layout.dim`` labelled
  ``fields:<name>,<name>,...`` with ``size`` = ``stride`` = the number of values; booleans are 1.0 / 0.0;
  ``+-inf`` is allowed (e.g. the capacity margin of an empty available wrench set), NaN is not.
* ``std_msgs/Float64MultiArray`` matrices: row-major, two ``layout.dim`` entries labelled
  ``rows:<name>,<name>,...`` and ``cols:<name>,...``. Example: a wrench matrix has
  ``dim[0] = {label: 'rows:fx,fy,mz', size: 3, stride: 3*m}`` and
  ``dim[1] = {label: 'cols:cable1,...,slider1', size: m, stride: m}``; ``data_offset = 0``.
* Actuator commands (``std_msgs/Float64MultiArray``): the ros2_control forward-command convention,
  flat ``data`` in the robot's ``actuator_names`` order (cable tensions in N, then active slider
  forces in N). The writer may add one ``layout.dim`` labelled ``actuators:<name>,...``; when present
  the reader checks that it matches the expected order (it catches a stale order after a change of
  slider status).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any, Iterable, Mapping, Sequence

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, PoseStamped, TwistStamped, WrenchStamped
from sensor_msgs.msg import JointState
from std_msgs.msg import ColorRGBA, Float64MultiArray, MultiArrayDimension
from visualization_msgs.msg import Marker, MarkerArray

from rcdpr_ros.core.errors import InputError
from rcdpr_ros.core.se3 import matrix_to_quaternion, quaternion_to_rotvec, rotvec_to_matrix

__all__ = [
    'ConversionError', 'JointStateArrays', 'LabelledMatrix',
    'joint_state_to_arrays', 'joint_state_from_arrays',
    'pose_from_msg', 'pose_to_msg', 'wrench_from_msg', 'wrench_to_msg',
    'matrix_from_msg', 'matrix_to_msg', 'actuator_command_from_msg', 'actuator_command_to_msg',
    'diagnostic_status', 'diagnostic_array', 'triangle_list_marker', 'stamp_from_seconds',
    'stamp_to_seconds', 'DIAGNOSTIC_LEVELS', 'WRENCH_ROWS',
    'twist_to_msg', 'twist_from_msg', 'labelled_vector_to_msg', 'labelled_vector_from_msg',
    'AWS_SUMMARY_FIELDS', 'aws_summary_to_msg', 'aws_summary_from_msg', 'ActuatorCommandWriter', 'ExtraJointWatch',
    'StampWatch',
    'fill_wrench_msg', 'pose6_to_msg', 'pose6_from_msg', 'wrench6_to_msg', 'fill_wrench6_msg', 'wrench6_from_msg',
    'twist6_to_msg', 'twist6_from_msg', 'robot_markers', 'WRENCH_ROWS6',
]

#: Row labels of a planar wrench ``(f_x, f_y, m_z)``.
WRENCH_ROWS = ('fx', 'fy', 'mz')
#: Row labels of a spatial wrench ``(f_x, f_y, f_z, m_x, m_y, m_z)``.
WRENCH_ROWS6 = ('fx', 'fy', 'fz', 'mx', 'my', 'mz')
#: Diagnostic level names accepted by :func:`diagnostic_status`.
DIAGNOSTIC_LEVELS = {'OK': DiagnosticStatus.OK, 'WARN': DiagnosticStatus.WARN,
                     'ERROR': DiagnosticStatus.ERROR, 'STALE': DiagnosticStatus.STALE}
#: Largest |q_x|, |q_y| of a unit quaternion accepted as a rotation about z.
PLANAR_QUATERNION_TOLERANCE = 1e-6
#: Largest relative deviation of the quaternion norm from 1.
QUATERNION_NORM_TOLERANCE = 1e-3


class ConversionError(InputError):
    """A message cannot be converted; the message names the field and the offending value.

    Attributes
    ----------
    field : str
        The message field at fault, e.g. ``'JointState.position'``.
    """

    def __init__(self, field: str, problem: str):
        super().__init__(f'{field}: {problem}')
        self.field = field


# ---------------------------------------------------------------------------------------------------
# helpers
# ---------------------------------------------------------------------------------------------------

def _finite_vector(values: Any, field: str, size: int | None = None) -> np.ndarray:
    try:
        arr = np.asarray(values, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ConversionError(field, f'not numeric ({values!r})') from exc
    if arr.ndim != 1:
        raise ConversionError(field, f'expected a flat sequence, got shape {arr.shape}')
    if size is not None and arr.shape[0] != size:
        raise ConversionError(field, f'expected {size} values, got {arr.shape[0]}')
    bad = np.flatnonzero(~np.isfinite(arr))
    if bad.size:
        raise ConversionError(f'{field}[{bad[0]}]', f'non-finite value {arr[bad[0]]}')
    return arr


def _finite_scalar(value: float, field: str) -> float:
    v = float(value)
    if not math.isfinite(v):
        raise ConversionError(field, f'non-finite value {v}')
    return v


def _check_frame(msg: Any, kind: str, expected_frame: str | None) -> None:
    """ConversionError naming ``<kind>.header.frame_id`` unless it is ``expected_frame`` (``None``: any)."""
    if expected_frame is not None and msg.header.frame_id != expected_frame:
        raise ConversionError(f'{kind}.header.frame_id', f'expected {expected_frame!r}, got {msg.header.frame_id!r}')


def _unit_quaternion(q: Any) -> np.ndarray:
    """``(x, y, z, w)`` of a ``PoseStamped`` orientation, finite and of norm 1 within
    :data:`QUATERNION_NORM_TOLERANCE`, normalised; ConversionError naming the field otherwise."""
    quat = np.array([_finite_scalar(getattr(q, c), f'PoseStamped.pose.orientation.{c}') for c in 'xyzw'])
    norm = float(np.linalg.norm(quat))
    if abs(norm - 1.0) > QUATERNION_NORM_TOLERANCE:
        raise ConversionError('PoseStamped.pose.orientation', f'not a unit quaternion (norm {norm:.6g}): '
                              f'{quat.tolist()}')
    return quat / norm


def stamp_from_seconds(seconds: float) -> Time:
    """``builtin_interfaces/Time`` from a time in seconds (>= 0)."""
    if not math.isfinite(seconds) or seconds < 0:
        raise ConversionError('stamp', f'time must be finite and >= 0, got {seconds}')
    sec = int(math.floor(seconds))
    nanosec = int(round((seconds - sec) * 1e9))
    if nanosec >= 1_000_000_000:
        sec, nanosec = sec + 1, nanosec - 1_000_000_000
    return Time(sec=sec, nanosec=nanosec)


def stamp_to_seconds(stamp: Time) -> float:
    """Seconds of a ``builtin_interfaces/Time``."""
    return float(stamp.sec) + 1e-9 * float(stamp.nanosec)


def _stamp(stamp: Any) -> Time:
    """Accept ``None`` (zero time), a Time message, an rclpy Time (``to_msg``) or seconds."""
    if stamp is None:
        return Time()
    if isinstance(stamp, Time):
        return stamp
    if hasattr(stamp, 'to_msg'):
        return stamp.to_msg()
    return stamp_from_seconds(float(stamp))


def _check_names(names: Sequence[str], field: str) -> tuple:
    names = tuple(str(n) for n in names)
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ConversionError(field, f'duplicate names {dup}')
    return names


# ---------------------------------------------------------------------------------------------------
# sensor_msgs/JointState
# ---------------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class JointStateArrays:
    """Joint state arrays in the order requested from :func:`joint_state_to_arrays`.

    Attributes
    ----------
    names : tuple of str, (J,)
    positions : ndarray, (J,)
        m for sliders and cables.
    velocities : ndarray (J,) or None
        m/s; ``None`` when the message carried no velocities.
    efforts : ndarray (J,) or None
        N (slider force, cable tension); ``None`` when the message carried no efforts.
    stamp : float
        Header stamp (s).
    """

    names: tuple
    positions: np.ndarray
    velocities: np.ndarray | None
    efforts: np.ndarray | None
    stamp: float

    def select(self, names: Sequence[str]) -> 'JointStateArrays':
        """Subset in the order of ``names`` (e.g. the sliders, or the cables)."""
        index = {n: k for k, n in enumerate(self.names)}
        missing = [n for n in names if n not in index]
        if missing:
            raise ConversionError('JointStateArrays.names', f'no joint(s) {missing}')
        idx = np.array([index[n] for n in names], dtype=int)
        return JointStateArrays(names=tuple(names), positions=self.positions[idx],
                                velocities=None if self.velocities is None else self.velocities[idx],
                                efforts=None if self.efforts is None else self.efforts[idx],
                                stamp=self.stamp)


class ExtraJointWatch:
    """Joints of ``joint_states`` that the robot does not have: ignored, but said once per name set.

    A merged joint-state topic (other devices on the same topic) is legitimate, so extra names are not
    an error (``joint_state_to_arrays(..., allow_extra=True)``); a typo in a driver's joint names is
    also an extra name plus a missing one, which is an error. :meth:`check` costs one tuple comparison
    while the names do not change.
    """

    def __init__(self) -> None:
        self._names: tuple | None = None
        self._expected: tuple | None = None
        self.extra: list = []

    def check(self, msg: JointState, joint_names: Sequence[str]) -> list | None:
        """The extra names when they changed since the last call (``[]``: none any more), else ``None``."""
        names, expected = tuple(msg.name), tuple(joint_names)
        if names == self._names and expected == self._expected:
            return None
        self._names, self._expected = names, expected
        known = set(expected)
        extra = [n for n in names if n not in known]
        changed = extra != self.extra
        self.extra = extra
        return extra if changed else None


class StampWatch:
    """Stamps of a sensor stream far from the receiver's clock or going backwards (replayed, frozen or
    skewed data; an unstamped sample is ~1.7e9 s old).

    Attributes
    ----------
    age : float
        Clock minus the last stamp (s).
    backwards : int
        Samples older than their predecessor so far.
    problem : str
        The last problem found ('' before any).
    problem_time : float
        ``time.monotonic()`` of that problem.
    """

    def __init__(self) -> None:
        self.last: float | None = None
        self.age = math.nan
        self.backwards = 0
        self.problem = ''
        self.problem_time = -math.inf

    def check(self, stamp: float, now: float, tolerance: float) -> str:
        """``''`` when ``stamp`` (s) is within ``tolerance`` (s) of ``now`` (s, the receiver's clock) and
        not older than the previous one; else the problem, also kept in :attr:`problem`."""
        age = now - stamp
        backwards = self.last is not None and stamp < self.last
        self.last, self.age = stamp, age
        if backwards:
            self.backwards += 1
        elif abs(age) <= tolerance:
            return ''
        self.problem = (f'joint_states stamp went backwards ({self.backwards} time(s))' if backwards
                        else f'joint_states stamps {age:.3g} s ' + ('old' if age > 0 else 'in the future')
                        + f' (stamp_tolerance_s {tolerance:g})')
        self.problem_time = time.monotonic()
        return self.problem

    def recent(self, within: float = 2.0) -> str:
        """:attr:`problem` if it was found less than ``within`` s ago, else ``''``."""
        return self.problem if time.monotonic() - self.problem_time < within else ''


def joint_state_to_arrays(msg: JointState, joint_names: Sequence[str], *, allow_extra: bool = False,
                          require_velocity: bool = False, require_effort: bool = False) -> JointStateArrays:
    """Read a ``JointState`` by name into arrays ordered as ``joint_names``.

    Parameters
    ----------
    msg : sensor_msgs.msg.JointState
    joint_names : sequence of str, (J,)
        Expected joints, in the order of the returned arrays (e.g. ``robot.joint_names``).
    allow_extra : bool
        Ignore joints of the message that are not in ``joint_names`` (default: reject them).
    require_velocity, require_effort : bool
        Reject a message whose ``velocity`` / ``effort`` is empty (by convention empty means
        "not measured"; it is returned as ``None`` otherwise).

    Raises
    ------
    ConversionError
        Length of ``position`` (or a non-empty ``velocity`` / ``effort``) differs from ``name``;
        duplicate, unknown or missing names; NaN or inf in a used entry. The message names the field,
        the joint and the value.
    """
    names = tuple(msg.name)
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ConversionError('JointState.name', f'duplicate joint names {dup}')
    n = len(names)
    fields = {}
    for field, required in (('position', True), ('velocity', require_velocity), ('effort', require_effort)):
        values = getattr(msg, field)
        if len(values) == 0 and not (required and n > 0) and field != 'position':
            fields[field] = None
            continue
        if len(values) != n:
            raise ConversionError(f'JointState.{field}', f'{len(values)} values for {n} names'
                                  + (' (empty: not measured)' if len(values) == 0 else ''))
        fields[field] = np.asarray(values, dtype=float)
    wanted = _check_names(joint_names, 'joint_names')
    index = {name: k for k, name in enumerate(names)}
    missing = [j for j in wanted if j not in index]
    if missing:
        raise ConversionError('JointState.name', f'missing joint(s) {missing}; got {list(names)}')
    if not allow_extra:
        unknown = [j for j in names if j not in set(wanted)]
        if unknown:
            raise ConversionError('JointState.name', f'unknown joint(s) {unknown}; expected {list(wanted)}')
    idx = np.array([index[j] for j in wanted], dtype=int)
    out = {}
    for field, values in fields.items():
        if values is None:
            out[field] = None
            continue
        sel = values[idx]
        bad = np.flatnonzero(~np.isfinite(sel))
        if bad.size:
            j = wanted[bad[0]]
            raise ConversionError(f'JointState.{field}[{index[j]}] ({j})', f'non-finite value {sel[bad[0]]}')
        out[field] = sel
    return JointStateArrays(names=wanted, positions=out['position'], velocities=out['velocity'],
                            efforts=out['effort'], stamp=stamp_to_seconds(msg.header.stamp))


def joint_state_from_arrays(names: Sequence[str], positions: Any, velocities: Any = None, efforts: Any = None,
                            *, stamp: Any = None, frame_id: str = '') -> JointState:
    """Build a ``JointState``; ``velocities`` / ``efforts`` omitted (``None``) stay empty.

    Parameters
    ----------
    names : sequence of str, (J,)
    positions, velocities, efforts : array_like, (J,)
        m, m/s, N for this package's joints.
    stamp : Time, rclpy Time, float seconds or None
    """
    names = _check_names(names, 'JointState.name')
    msg = JointState()
    msg.header.stamp = _stamp(stamp)
    msg.header.frame_id = frame_id
    msg.name = list(names)
    msg.position = _finite_vector(positions, 'JointState.position', len(names)).tolist()
    if velocities is not None:
        msg.velocity = _finite_vector(velocities, 'JointState.velocity', len(names)).tolist()
    if efforts is not None:
        msg.effort = _finite_vector(efforts, 'JointState.effort', len(names)).tolist()
    return msg


# ---------------------------------------------------------------------------------------------------
# geometry_msgs/PoseStamped, WrenchStamped
# ---------------------------------------------------------------------------------------------------

def pose_to_msg(pose: Any, frame_id: str = 'world', *, stamp: Any = None) -> PoseStamped:
    """``PoseStamped`` of a planar pose ``(x, y, phi)`` (m, m, rad) in the plane z = 0 of ``frame_id``."""
    x, y, phi = _finite_vector(pose, 'pose', 3)
    msg = PoseStamped()
    msg.header.stamp = _stamp(stamp)
    msg.header.frame_id = frame_id
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = float(x), float(y), 0.0
    msg.pose.orientation.z = math.sin(0.5 * phi)
    msg.pose.orientation.w = math.cos(0.5 * phi)
    return msg


def pose_from_msg(msg: PoseStamped, *, expected_frame: str | None = None) -> tuple:
    """Planar pose of a ``PoseStamped``.

    Returns
    -------
    pose : ndarray, (3,)
        ``(x, y, phi)`` with ``phi`` in ``(-pi, pi]`` (rad); ``position.z`` is not part of a planar pose
        and is ignored.
    frame_id : str

    Raises
    ------
    ConversionError
        Non-finite values, a quaternion that is not unit (norm off by more than 0.1 %), or a rotation
        that is not about z (``|q_x|`` or ``|q_y|`` above 1e-6); wrong frame when ``expected_frame``
        is given.
    """
    _check_frame(msg, 'PoseStamped', expected_frame)
    p, q = msg.pose.position, msg.pose.orientation
    x = _finite_scalar(p.x, 'PoseStamped.pose.position.x')
    y = _finite_scalar(p.y, 'PoseStamped.pose.position.y')
    quat = _unit_quaternion(q)
    if abs(quat[0]) > PLANAR_QUATERNION_TOLERANCE or abs(quat[1]) > PLANAR_QUATERNION_TOLERANCE:
        raise ConversionError('PoseStamped.pose.orientation',
                              f'not a rotation about z (non-planar): x={quat[0]:.6g}, y={quat[1]:.6g}')
    phi = 2.0 * math.atan2(quat[2], quat[3])
    phi = -((-phi + math.pi) % (2 * math.pi) - math.pi)  # (-pi, pi]
    return np.array([x, y, phi]), msg.header.frame_id


def wrench_to_msg(wrench: Any, frame_id: str, *, stamp: Any = None) -> WrenchStamped:
    """``WrenchStamped`` of a planar wrench ``(f_x, f_y, m_z)`` (N, N, N m) expressed in ``frame_id``."""
    fx, fy, mz = _finite_vector(wrench, 'wrench', 3)
    msg = WrenchStamped()
    msg.header.stamp = _stamp(stamp)
    msg.header.frame_id = frame_id
    msg.wrench.force.x, msg.wrench.force.y, msg.wrench.torque.z = float(fx), float(fy), float(mz)
    return msg


def fill_wrench_msg(msg: WrenchStamped, wrench: Any, frame_id: str, stamp: Time) -> WrenchStamped:
    """Write a planar wrench into an existing ``WrenchStamped`` (a publisher may reuse one message).

    Same content as :func:`wrench_to_msg` without building a new message (which costs more than the
    rest of a 1 kHz allocation cycle); ``stamp`` must be a ``builtin_interfaces/Time``.

    Raises
    ------
    ConversionError
        ``wrench`` is not 3 finite values.
    """
    fx, fy, mz = (float(v) for v in wrench)
    if not (math.isfinite(fx) and math.isfinite(fy) and math.isfinite(mz)):
        _finite_vector(wrench, 'wrench', 3)   # raises naming the entry
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    f, t = msg.wrench.force, msg.wrench.torque
    f.x, f.y, t.z = fx, fy, mz
    return msg


def wrench_from_msg(msg: WrenchStamped, *, expected_frame: str | None = None,
                    out_of_plane_tolerance: float = 1e-9) -> tuple:
    """Planar wrench of a ``WrenchStamped``.

    Returns
    -------
    wrench : ndarray, (3,)
        ``(f_x, f_y, m_z)`` (N, N, N m).
    frame_id : str

    Raises
    ------
    ConversionError
        Non-finite values; an out-of-plane component (``force.z``, ``torque.x``, ``torque.y``) larger
        than ``out_of_plane_tolerance``, which a planar robot cannot produce; wrong frame.
    """
    _check_frame(msg, 'WrenchStamped', expected_frame)
    f, t = msg.wrench.force, msg.wrench.torque
    for name, value in (('force.z', f.z), ('torque.x', t.x), ('torque.y', t.y)):
        v = _finite_scalar(value, f'WrenchStamped.wrench.{name}')
        if abs(v) > out_of_plane_tolerance:
            raise ConversionError(f'WrenchStamped.wrench.{name}', f'out-of-plane component {v} '
                                  f'(a planar robot has only force.x, force.y, torque.z)')
    w = np.array([_finite_scalar(f.x, 'WrenchStamped.wrench.force.x'),
                  _finite_scalar(f.y, 'WrenchStamped.wrench.force.y'),
                  _finite_scalar(t.z, 'WrenchStamped.wrench.torque.z')])
    return w, msg.header.frame_id


# ---------------------------------------------------------------------------------------------------
# std_msgs/Float64MultiArray: labelled matrices and actuator commands
# ---------------------------------------------------------------------------------------------------

def _label(kind: str, names: Sequence[str], field: str) -> str:
    names = _check_names(names, field)
    for n in names:
        if not n or ',' in n or ':' in n:
            raise ConversionError(field, f'name {n!r} must be non-empty without "," or ":"')
    return f'{kind}:' + ','.join(names)


def _parse_label(label: str, kind: str, field: str) -> tuple:
    prefix = f'{kind}:'
    if not label.startswith(prefix):
        raise ConversionError(field, f'label {label!r} does not start with {prefix!r}')
    body = label[len(prefix):]
    names = tuple(body.split(',')) if body else ()
    if any(not n for n in names):
        raise ConversionError(field, f'label {label!r} has an empty name')
    return _check_names(names, field)


@dataclass(frozen=True)
class LabelledMatrix:
    """A matrix with row and column names, as read by :func:`matrix_from_msg`.

    Attributes
    ----------
    matrix : ndarray, (r, c)
    row_names : tuple of str, (r,)
    col_names : tuple of str, (c,)
    """

    matrix: np.ndarray
    row_names: tuple
    col_names: tuple


def matrix_to_msg(matrix: Any, row_names: Sequence[str], col_names: Sequence[str]) -> Float64MultiArray:
    """Row-major ``Float64MultiArray`` with labelled ``rows:`` / ``cols:`` dimensions.

    Parameters
    ----------
    matrix : array_like, (r, c)
    row_names : sequence of str, (r,)
        E.g. :data:`WRENCH_ROWS` for a wrench matrix.
    col_names : sequence of str, (c,)
        E.g. the robot's ``actuator_names``.
    """
    try:
        m = np.asarray(matrix, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ConversionError('matrix', f'not numeric ({matrix!r})') from exc
    if m.ndim != 2:
        raise ConversionError('matrix', f'expected a 2-D array, got shape {m.shape}')
    r, c = m.shape
    if len(row_names) != r or len(col_names) != c:
        raise ConversionError('matrix', f'shape {m.shape} does not match {len(row_names)} row names and '
                              f'{len(col_names)} column names')
    _finite_vector(m.ravel(), 'matrix')
    msg = Float64MultiArray()
    msg.layout.data_offset = 0
    msg.layout.dim = [
        MultiArrayDimension(label=_label('rows', row_names, 'row_names'), size=r, stride=r * c),
        MultiArrayDimension(label=_label('cols', col_names, 'col_names'), size=c, stride=c),
    ]
    msg.data = m.ravel().tolist()
    return msg


def matrix_from_msg(msg: Float64MultiArray, *, expected_rows: Sequence[str] | None = None,
                    expected_cols: Sequence[str] | None = None) -> LabelledMatrix:
    """Matrix and names of a ``Float64MultiArray`` written by :func:`matrix_to_msg`.

    Raises
    ------
    ConversionError
        Not two dimensions; labels not ``rows:...`` / ``cols:...`` or with a name count different from
        the size; strides not row-major; data of the wrong length or non-finite; names different from
        ``expected_rows`` / ``expected_cols`` when given.
    """
    dims = msg.layout.dim
    if len(dims) != 2:
        raise ConversionError('Float64MultiArray.layout.dim', f'expected 2 dimensions, got {len(dims)}')
    rows = _parse_label(dims[0].label, 'rows', 'Float64MultiArray.layout.dim[0].label')
    cols = _parse_label(dims[1].label, 'cols', 'Float64MultiArray.layout.dim[1].label')
    r, c = int(dims[0].size), int(dims[1].size)
    if len(rows) != r:
        raise ConversionError('Float64MultiArray.layout.dim[0]', f'size {r} but {len(rows)} row names')
    if len(cols) != c:
        raise ConversionError('Float64MultiArray.layout.dim[1]', f'size {c} but {len(cols)} column names')
    if int(dims[0].stride) != r * c or int(dims[1].stride) != c:
        raise ConversionError('Float64MultiArray.layout.dim', f'strides ({dims[0].stride}, {dims[1].stride}) '
                              f'are not row-major ({r * c}, {c})')
    off = int(msg.layout.data_offset)
    data = _finite_vector(msg.data, 'Float64MultiArray.data')
    if data.shape[0] != off + r * c:
        raise ConversionError('Float64MultiArray.data', f'{data.shape[0]} values, expected data_offset {off} '
                              f'+ {r} x {c}')
    if expected_rows is not None and tuple(expected_rows) != rows:
        raise ConversionError('Float64MultiArray.layout.dim[0].label',
                              f'rows {list(rows)} differ from expected {list(expected_rows)}')
    if expected_cols is not None and tuple(expected_cols) != cols:
        raise ConversionError('Float64MultiArray.layout.dim[1].label',
                              f'columns {list(cols)} differ from expected {list(expected_cols)}')
    return LabelledMatrix(matrix=data[off:].reshape(r, c), row_names=rows, col_names=cols)


def actuator_command_to_msg(values: Any, actuator_names: Sequence[str], *,
                            label: bool = True) -> Float64MultiArray:
    """Actuator command (ros2_control forward-command convention) for ``sim_hardware`` or a driver.

    Parameters
    ----------
    values : array_like, (m,)
        Cable tensions then active slider forces (N), in ``actuator_names`` order.
    actuator_names : sequence of str, (m,)
        The robot's ``actuator_names``.
    label : bool
        Add one ``layout.dim`` labelled ``actuators:<names>`` so the receiver can check the order
        (readers that ignore the layout, like ros2_control's forward controllers, are unaffected).
    """
    names = _check_names(actuator_names, 'actuator_names')
    v = _finite_vector(values, 'actuator command', len(names))
    msg = Float64MultiArray()
    if label:
        msg.layout.dim = [MultiArrayDimension(label=_label('actuators', names, 'actuator_names'),
                                              size=len(names), stride=len(names))]
    msg.data = v.tolist()
    return msg


class ActuatorCommandWriter:
    """:func:`actuator_command_to_msg` for one fixed actuator order, for high-rate publishers.

    The names and the ``actuators:`` label are validated and built once; each call only checks the
    values (count, finite) and fills a new message.

    Parameters
    ----------
    actuator_names : sequence of str, (m,)
    label : bool
        Add the ``actuators:<names>`` layout dimension (see :func:`actuator_command_to_msg`).
    """

    def __init__(self, actuator_names: Sequence[str], *, label: bool = True):
        self.names = _check_names(actuator_names, 'actuator_names')
        self._dims = [MultiArrayDimension(label=_label('actuators', self.names, 'actuator_names'),
                                          size=len(self.names), stride=len(self.names))] if label else []

    def __call__(self, values: Any) -> Float64MultiArray:
        """The message of ``values`` (m,) (N); raises :class:`ConversionError` like
        :func:`actuator_command_to_msg`."""
        v = np.asarray(values, dtype=float)
        if v.shape != (len(self.names),) or not np.isfinite(v).all():
            _finite_vector(values, 'actuator command', len(self.names))   # raises with the details
        msg = Float64MultiArray()
        msg.layout.dim = list(self._dims)
        msg.data = v.tolist()
        return msg


def actuator_command_from_msg(msg: Float64MultiArray, actuator_names: Sequence[str]) -> np.ndarray:
    """Command vector ``(m,)`` of an actuator command message, in ``actuator_names`` order.

    Raises
    ------
    ConversionError
        Wrong number of values; NaN or inf; a non-zero ``data_offset``; an ``actuators:`` label whose
        names differ from ``actuator_names`` (e.g. sent for another slider status).
    """
    names = tuple(actuator_names)
    if msg.layout.data_offset != 0:
        raise ConversionError('Float64MultiArray.layout.data_offset', f'must be 0, got {msg.layout.data_offset}')
    if len(msg.layout.dim) > 1:
        raise ConversionError('Float64MultiArray.layout.dim', f'expected at most 1 dimension, got '
                              f'{len(msg.layout.dim)}')
    if len(msg.layout.dim) == 1 and msg.layout.dim[0].label:
        got = _parse_label(msg.layout.dim[0].label, 'actuators', 'Float64MultiArray.layout.dim[0].label')
        if got != names:
            raise ConversionError('Float64MultiArray.layout.dim[0].label',
                                  f'actuators {list(got)} differ from expected {list(names)}')
    if len(msg.data) != len(names):
        raise ConversionError('Float64MultiArray.data', f'{len(msg.data)} values, expected {len(names)} '
                              f'({", ".join(names)})')
    v = np.asarray(msg.data, dtype=float)
    bad = np.flatnonzero(~np.isfinite(v))
    if bad.size:
        raise ConversionError(f'Float64MultiArray.data[{bad[0]}] ({names[bad[0]]})', f'non-finite value {v[bad[0]]}')
    return v


# ---------------------------------------------------------------------------------------------------
# diagnostic_msgs
# ---------------------------------------------------------------------------------------------------

def _format_value(value: Any) -> str:
    if isinstance(value, (bool, np.bool_)):
        return 'true' if value else 'false'
    if isinstance(value, (float, np.floating)):
        return f'{float(value):.6g}'
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, (list, tuple)):
        return '[' + ', '.join(_format_value(v) for v in value) + ']'
    return str(value)


def _level(level: Any) -> bytes:
    if isinstance(level, str):
        try:
            return DIAGNOSTIC_LEVELS[level.upper()]
        except KeyError as exc:
            raise ConversionError('DiagnosticStatus.level', f'{level!r} is not one of '
                                  f'{sorted(DIAGNOSTIC_LEVELS)}') from exc
    if isinstance(level, bytes):
        if level not in DIAGNOSTIC_LEVELS.values():
            raise ConversionError('DiagnosticStatus.level', f'invalid level {level!r}')
        return level
    if isinstance(level, (int, np.integer)) and 0 <= int(level) <= 3:
        return bytes([int(level)])
    raise ConversionError('DiagnosticStatus.level', f'invalid level {level!r}')


def diagnostic_status(name: str, level: Any, message: str, values: Mapping[str, Any] | None = None, *,
                      hardware_id: str = '') -> DiagnosticStatus:
    """``DiagnosticStatus`` with one ``KeyValue`` per entry of ``values``.

    Parameters
    ----------
    name : str
        Conventionally ``'<node name>: <what>'``.
    level : 'OK' | 'WARN' | 'ERROR' | 'STALE', an int 0..3, or a ``DiagnosticStatus`` byte constant
    values : mapping
        Values are formatted as text: floats with 6 significant digits, booleans as ``true``/``false``,
        sequences and arrays as ``[a, b, ...]``.
    """
    st = DiagnosticStatus()
    st.level = _level(level)
    st.name = str(name)
    st.message = str(message)
    st.hardware_id = str(hardware_id)
    st.values = [KeyValue(key=str(k), value=_format_value(v)) for k, v in (values or {}).items()]
    return st


def diagnostic_array(statuses: Iterable[DiagnosticStatus], *, stamp: Any = None) -> DiagnosticArray:
    """``DiagnosticArray`` for ``/diagnostics``."""
    arr = DiagnosticArray()
    arr.header.stamp = _stamp(stamp)
    arr.status = list(statuses)
    return arr


# ---------------------------------------------------------------------------------------------------
# visualization_msgs/Marker
# ---------------------------------------------------------------------------------------------------

def triangle_list_marker(vertices: Any, triangles: Any, *, frame_id: str, scale: Any = 1.0,
                         offset: Any = (0.0, 0.0, 0.0), ns: str = '', marker_id: int = 0,
                         color: Sequence[float] = (0.2, 0.6, 1.0, 0.5), stamp: Any = None) -> Marker:
    """``Marker`` of type ``TRIANGLE_LIST`` for a triangulated surface (e.g. an available wrench set).

    Parameters
    ----------
    vertices : array_like, (V, 3)
        Vertex coordinates, e.g. wrenches ``(f_x, f_y, m_z)`` in N, N, N m.
    triangles : array_like of int, (T, 3)
        Vertex indices of each triangle.
    frame_id : str
        Frame in which the marker is drawn.
    scale : float or array_like (3,)
        Factor(s) from vertex units to metres in RViz, e.g. ``(0.01, 0.01, 0.1)`` draws 1 N as 1 cm
        and 1 N m as 10 cm. (``Marker.scale`` itself is 1 for a triangle list.)
    offset : array_like, (3,)
        Position (m) of the vertex origin in ``frame_id``.
    color : (r, g, b, a) in [0, 1]
    """
    try:
        v = np.asarray(vertices, dtype=float)
        t = np.asarray(triangles)
    except (TypeError, ValueError) as exc:
        raise ConversionError('vertices', f'not numeric ({exc})') from exc
    if v.ndim != 2 or v.shape[1] != 3:
        raise ConversionError('vertices', f'expected shape (V, 3), got {v.shape}')
    _finite_vector(v.ravel(), 'vertices')
    if t.size == 0:
        t = t.reshape(0, 3)
    if t.ndim != 2 or t.shape[1] != 3:
        raise ConversionError('triangles', f'expected shape (T, 3), got {t.shape}')
    if not np.issubdtype(t.dtype, np.integer):
        raise ConversionError('triangles', f'expected integer indices, got dtype {t.dtype}')
    if t.size and (t.min() < 0 or t.max() >= v.shape[0]):
        raise ConversionError('triangles', f'index out of range 0..{v.shape[0] - 1}: min {t.min()}, max {t.max()}')
    s = np.broadcast_to(np.asarray(scale, dtype=float), (3,))
    _finite_vector(s, 'scale', 3)
    o = _finite_vector(offset, 'offset', 3)
    c = _finite_vector(color, 'color', 4)
    if np.any((c < 0) | (c > 1)):
        raise ConversionError('color', f'components must be in [0, 1], got {c.tolist()}')
    m = Marker()
    m.header.stamp = _stamp(stamp)
    m.header.frame_id = frame_id
    m.ns = ns
    m.id = int(marker_id)
    m.type = Marker.TRIANGLE_LIST
    m.action = Marker.ADD
    m.pose.orientation.w = 1.0
    m.scale.x = m.scale.y = m.scale.z = 1.0
    m.color = ColorRGBA(r=float(c[0]), g=float(c[1]), b=float(c[2]), a=float(c[3]))
    pts = v[t.ravel()] * s + o
    m.points = [Point(x=float(p[0]), y=float(p[1]), z=float(p[2])) for p in pts]
    return m


# ---------------------------------------------------------------------------------------------------
# geometry_msgs/TwistStamped
# ---------------------------------------------------------------------------------------------------

def twist_to_msg(twist: Any, frame_id: str = 'world', *, stamp: Any = None) -> TwistStamped:
    """``TwistStamped`` of a planar twist ``(v_x, v_y, omega)`` (m/s, m/s, rad/s) in ``frame_id``."""
    vx, vy, wz = _finite_vector(twist, 'twist', 3)
    msg = TwistStamped()
    msg.header.stamp = _stamp(stamp)
    msg.header.frame_id = frame_id
    msg.twist.linear.x, msg.twist.linear.y, msg.twist.angular.z = float(vx), float(vy), float(wz)
    return msg


def twist_from_msg(msg: TwistStamped, *, expected_frame: str | None = None,
                   out_of_plane_tolerance: float = 1e-9) -> tuple:
    """Planar twist of a ``TwistStamped``.

    Returns
    -------
    twist : ndarray, (3,)
        ``(v_x, v_y, omega)`` (m/s, m/s, rad/s).
    frame_id : str

    Raises
    ------
    ConversionError
        Non-finite values, an out-of-plane component above ``out_of_plane_tolerance``, wrong frame.
    """
    _check_frame(msg, 'TwistStamped', expected_frame)
    lin, ang = msg.twist.linear, msg.twist.angular
    for name, value in (('linear.z', lin.z), ('angular.x', ang.x), ('angular.y', ang.y)):
        v = _finite_scalar(value, f'TwistStamped.twist.{name}')
        if abs(v) > out_of_plane_tolerance:
            raise ConversionError(f'TwistStamped.twist.{name}', f'out-of-plane component {v}')
    t = np.array([_finite_scalar(lin.x, 'TwistStamped.twist.linear.x'),
                  _finite_scalar(lin.y, 'TwistStamped.twist.linear.y'),
                  _finite_scalar(ang.z, 'TwistStamped.twist.angular.z')])
    return t, msg.header.frame_id


# ---------------------------------------------------------------------------------------------------
# labelled vectors (std_msgs/Float64MultiArray with one 'fields:' dimension)
# ---------------------------------------------------------------------------------------------------

def labelled_vector_to_msg(values: Mapping[str, Any], kind: str = 'fields') -> Float64MultiArray:
    """``Float64MultiArray`` with one dimension labelled ``<kind>:<name>,...`` (booleans -> 1.0 / 0.0).

    Raises
    ------
    ConversionError
        A value that is not a number or is NaN; a name with ``,`` or ``:``.
    """
    names = list(values)
    data = []
    for name in names:
        v = values[name]
        try:
            x = float(v)
        except (TypeError, ValueError) as exc:
            raise ConversionError(f'{kind}.{name}', f'not numeric ({v!r})') from exc
        if math.isnan(x):
            raise ConversionError(f'{kind}.{name}', 'NaN')
        data.append(x)
    msg = Float64MultiArray()
    msg.layout.data_offset = 0
    msg.layout.dim = [MultiArrayDimension(label=_label(kind, names, f'{kind} names'), size=len(names),
                                          stride=len(names))]
    msg.data = data
    return msg


def labelled_vector_from_msg(msg: Float64MultiArray, kind: str = 'fields',
                             expected: Sequence[str] | None = None) -> dict:
    """``name -> value`` of a labelled vector written by :func:`labelled_vector_to_msg`.

    Raises
    ------
    ConversionError
        Not exactly one dimension, a label without the ``<kind>:`` prefix, a size or data length that
        differs from the names, NaN values, or missing ``expected`` names.
    """
    dims = msg.layout.dim
    if len(dims) != 1:
        raise ConversionError('Float64MultiArray.layout.dim', f'expected 1 dimension, got {len(dims)}')
    names = _parse_label(dims[0].label, kind, 'Float64MultiArray.layout.dim[0].label')
    if int(dims[0].size) != len(names) or len(msg.data) != len(names) + int(msg.layout.data_offset):
        raise ConversionError('Float64MultiArray.data', f'{len(msg.data)} values and size {dims[0].size} for '
                              f'{len(names)} names')
    data = np.asarray(msg.data, dtype=float)[int(msg.layout.data_offset):]
    bad = np.flatnonzero(np.isnan(data))
    if bad.size:
        raise ConversionError(f'Float64MultiArray.data[{bad[0]}] ({names[bad[0]]})', 'NaN')
    out = {n: float(v) for n, v in zip(names, data)}
    if expected is not None:
        missing = [n for n in expected if n not in out]
        if missing:
            raise ConversionError('Float64MultiArray.layout.dim[0].label', f'missing field(s) {missing}')
    return out


#: Fields of ``aws_summary``, in message order.
AWS_SUMMARY_FIELDS = ('capacity_margin', 'feasible', 'wrench_closure', 'volume', 'images', 'hull_vertices',
                      'internal_vertices', 'facets')


def aws_summary_to_msg(summary: Any) -> Float64MultiArray:
    """``aws_summary`` message of an :class:`~rcdpr_ros.core.aws.AwsSummary` (or a mapping with its
    :data:`AWS_SUMMARY_FIELDS`)."""
    get = summary.get if isinstance(summary, Mapping) else (lambda k: getattr(summary, k))
    return labelled_vector_to_msg({k: get(k) for k in AWS_SUMMARY_FIELDS})


def aws_summary_from_msg(msg: Float64MultiArray) -> dict:
    """Fields of an ``aws_summary`` message; booleans back to ``bool``, counts to ``int``."""
    d = labelled_vector_from_msg(msg, expected=AWS_SUMMARY_FIELDS)
    for k in ('feasible', 'wrench_closure'):
        d[k] = d[k] != 0.0
    for k in ('images', 'hull_vertices', 'internal_vertices', 'facets'):
        d[k] = int(round(d[k]))
    return d


# ---------------------------------------------------------------------------------------------------
# spatial (6-DOF) robots: full poses, wrenches and twists; the robot drawn in 3D
# ---------------------------------------------------------------------------------------------------

def pose6_to_msg(pose: Any, frame_id: str = 'world', *, stamp: Any = None) -> PoseStamped:
    """``PoseStamped`` of a spatial pose ``(x, y, z, rx, ry, rz)`` (m, rotation vector, rad); quaternion ``w >= 0``."""
    p = _finite_vector(pose, 'pose', 6)
    q = matrix_to_quaternion(rotvec_to_matrix(p[3:]))
    msg = PoseStamped()
    msg.header.stamp = _stamp(stamp)
    msg.header.frame_id = frame_id
    pos, o = msg.pose.position, msg.pose.orientation
    pos.x, pos.y, pos.z = float(p[0]), float(p[1]), float(p[2])
    o.x, o.y, o.z, o.w = (float(v) for v in q)
    return msg


def pose6_from_msg(msg: PoseStamped, *, expected_frame: str | None = None) -> tuple:
    """Spatial pose ``(x, y, z, rx, ry, rz)`` (6,) of a ``PoseStamped`` and its frame_id.

    Raises
    ------
    ConversionError
        Non-finite values, a quaternion that is not unit (norm off by more than 0.1 %), wrong frame.
    """
    _check_frame(msg, 'PoseStamped', expected_frame)
    p, q = msg.pose.position, msg.pose.orientation
    pos = [_finite_scalar(getattr(p, c), f'PoseStamped.pose.position.{c}') for c in 'xyz']
    return np.concatenate([pos, quaternion_to_rotvec(_unit_quaternion(q))]), msg.header.frame_id


def wrench6_to_msg(wrench: Any, frame_id: str, *, stamp: Any = None) -> WrenchStamped:
    """``WrenchStamped`` of a spatial wrench ``(f_x, f_y, f_z, m_x, m_y, m_z)`` (N, N m) in ``frame_id``."""
    return fill_wrench6_msg(WrenchStamped(), wrench, frame_id, _stamp(stamp))


def fill_wrench6_msg(msg: WrenchStamped, wrench: Any, frame_id: str, stamp: Time) -> WrenchStamped:
    """Write a spatial wrench (6,) into an existing ``WrenchStamped`` (ConversionError for non-finite values)."""
    w = _finite_vector(wrench, 'wrench', 6).tolist()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    f, t = msg.wrench.force, msg.wrench.torque
    f.x, f.y, f.z, t.x, t.y, t.z = w
    return msg


def wrench6_from_msg(msg: WrenchStamped, *, expected_frame: str | None = None) -> tuple:
    """Spatial wrench (6,) (N, N m) of a ``WrenchStamped`` (all six fields) and its frame_id.

    Raises
    ------
    ConversionError
        Non-finite values (naming the field); wrong frame.
    """
    _check_frame(msg, 'WrenchStamped', expected_frame)
    f, t = msg.wrench.force, msg.wrench.torque
    w = [_finite_scalar(getattr(f, c), f'WrenchStamped.wrench.force.{c}') for c in 'xyz']
    w += [_finite_scalar(getattr(t, c), f'WrenchStamped.wrench.torque.{c}') for c in 'xyz']
    return np.array(w), msg.header.frame_id


def twist6_to_msg(twist: Any, frame_id: str = 'world', *, stamp: Any = None) -> TwistStamped:
    """``TwistStamped`` of a spatial twist ``(v, w)`` (6,) (m/s, rad/s) in ``frame_id``."""
    v = _finite_vector(twist, 'twist', 6).tolist()
    msg = TwistStamped()
    msg.header.stamp = _stamp(stamp)
    msg.header.frame_id = frame_id
    lin, ang = msg.twist.linear, msg.twist.angular
    lin.x, lin.y, lin.z, ang.x, ang.y, ang.z = v
    return msg


def twist6_from_msg(msg: TwistStamped, *, expected_frame: str | None = None) -> tuple:
    """Spatial twist (6,) of a ``TwistStamped`` and its frame_id (ConversionError for non-finite values)."""
    _check_frame(msg, 'TwistStamped', expected_frame)
    lin, ang = msg.twist.linear, msg.twist.angular
    v = [_finite_scalar(getattr(lin, c), f'TwistStamped.twist.linear.{c}') for c in 'xyz']
    v += [_finite_scalar(getattr(ang, c), f'TwistStamped.twist.angular.{c}') for c in 'xyz']
    return np.array(v), msg.header.frame_id


def _line_marker(points: np.ndarray, frame_id: str, ns: str, stamp: Time, width: float, color: Sequence[float],
                 colors: np.ndarray | None = None) -> Marker:
    """``LINE_LIST`` marker of point pairs (2 L, 3) (m), one colour or one per point."""
    m = Marker()
    m.header.stamp = stamp
    m.header.frame_id = frame_id
    m.ns, m.id, m.type, m.action = ns, 0, Marker.LINE_LIST, Marker.ADD
    m.pose.orientation.w = 1.0
    m.scale.x = float(width)
    m.color = ColorRGBA(r=float(color[0]), g=float(color[1]), b=float(color[2]), a=float(color[3]))
    m.points = [Point(x=float(p[0]), y=float(p[1]), z=float(p[2])) for p in points]
    if colors is not None:
        m.colors = [ColorRGBA(r=float(c[0]), g=float(c[1]), b=float(c[2]), a=float(c[3])) for c in colors]
    return m


def tension_colours(tensions: Any, lower: Any, upper: Any) -> np.ndarray:
    """RGBA (n, 4) per cable: blue at ``T_min``, green half-way, red at ``T_max``; grey for a slack cable."""
    t = np.asarray(tensions, dtype=float)
    frac = np.clip((t - lower) / np.maximum(np.asarray(upper) - lower, 1e-12), 0.0, 1.0)
    rgba = np.stack([np.clip(2 * frac - 1, 0, 1), 1 - np.abs(2 * frac - 1), np.clip(1 - 2 * frac, 0, 1),
                     np.ones_like(frac)], -1)
    rgba[t <= 0] = (0.5, 0.5, 0.5, 1.0)
    return rgba


def robot_markers(robot: Any, geometry: Any, tensions: Any, *, frame_id: str = 'world',
                  stamp: Any = None) -> MarkerArray:
    """The robot in 3D: frame box edges, rails, cables (coloured by tension) and the platform box.

    Parameters
    ----------
    robot : SpatialRobot
    geometry : SpatialGeometry
        One configuration (:func:`~rcdpr_ros.core.se3.spatial_geometry`): pivots, exit and attachment points.
    tensions : array_like, (n,)
        Cable tensions (N) for the colours (:func:`tension_colours`).

    Returns
    -------
    MarkerArray
        Namespaces ``frame``, ``rails``, ``cables`` (``LINE_LIST``) and ``platform`` (``CUBE`` at the pose).
    """
    st = _stamp(stamp)
    t = _finite_vector(tensions, 'tensions', robot.n_cables)
    lo, hi = robot.frame_bounds
    corners = np.array([[(hi if (k >> a) & 1 else lo)[a] for a in range(3)] for k in range(8)])
    edges = [(a, b) for a in range(8) for b in range(a + 1, 8) if bin(a ^ b).count('1') == 1]
    frame = _line_marker(corners[np.array(edges).ravel()], frame_id, 'frame', st, 0.01, (0.6, 0.6, 0.6, 1.0))
    rails = []
    for i in robot.slider_chains:
        rail = robot.chains[i].slider.rail
        rails += [rail.point(rail.travel[0]), rail.point(rail.travel[1])]
    rail_m = _line_marker(np.array(rails).reshape(-1, 3), frame_id, 'rails', st, 0.02, (0.2, 0.2, 0.2, 1.0))
    ends = np.stack([np.asarray(geometry.exit_points).T, np.asarray(geometry.attachment_points).T], 1).reshape(-1, 3)
    colours = np.repeat(tension_colours(t, robot.tension_min, robot.tension_max), 2, axis=0)
    cables = _line_marker(ends, frame_id, 'cables', st, 0.005, (1.0, 1.0, 1.0, 1.0), colours)
    box = Marker()
    box.header.stamp, box.header.frame_id = st, frame_id
    box.ns, box.id, box.type, box.action = 'platform', 0, Marker.CUBE, Marker.ADD
    p = np.asarray(geometry.position, dtype=float)
    q = matrix_to_quaternion(np.asarray(geometry.rotation, dtype=float))
    box.pose.position.x, box.pose.position.y, box.pose.position.z = (float(v) for v in p)
    o = box.pose.orientation
    o.x, o.y, o.z, o.w = (float(v) for v in q)
    box.scale.x, box.scale.y, box.scale.z = (float(max(v, 1e-3)) for v in robot.platform.size)
    box.color = ColorRGBA(r=0.9, g=0.6, b=0.1, a=0.9)
    return MarkerArray(markers=[frame, rail_m, cables, box])
