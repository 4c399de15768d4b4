r"""Spatial (6-DOF) r-CDPR description: the planar chain model lifted to 3D, loaded and validated from YAML.

The chain is the planar one (:mod:`rcdpr_ros.core.robot`) with 3-vectors: ``P R P R`` (slider on a rail,
pivot at the exit point, cable, contact at the platform) or ``R P R`` (fixed exit point, cable, contact).
In 3D the pivot and the contact are spherical joints (a cable cannot transmit a moment about any axis);
the joint list, the statuses (``active`` / ``passive`` / ``locked``), the slider equilibrium and the
joint naming are those of the planar robot, so the planar YAML layout reads unchanged with 3-vectors.
A spatial description says ``dof: 6`` at top level; :func:`~rcdpr_ros.core.robot.load_robot` hands it
to :func:`spatial_robot_from_dict`.

Additions of the spatial model
------------------------------
* **Rails** are 3D segments ``origin + s * direction``, ``s`` in ``travel``. A rail of zero length
  (``travel: [s0, s0]``) or a locked slider is a fixed exit point on a rail.
* **Pulley** (optional, on the pivot joint): ``pulley: {radius: r, axis: [ax, ay, az]}``. The pivot
  point ``A`` is where the cable arrives along the swivel axis ``z_A = axis``; the pulley swivels
  about ``z_A`` to face the attachment and the cable leaves it at a tangent point ``C``, which is the
  effective exit point of the wrench model (the model of Pott's WireX: :mod:`rcdpr_ros.core.se3`).
* **Platform**: ``mass`` (kg), ``center_of_gravity`` (m, platform frame), ``inertia`` (kg m^2 about the
  centre of gravity, platform frame: 3 principal values or a symmetric 3 x 3 matrix), ``size``
  (m, bounding box for plots and validation of the attachments), damping (simulator).
* **Frame**: ``size: [X, Y, Z]`` (m) and ``center: [x, y, z]`` (m, world): an axis-aligned box that
  bounds the workspace sweeps.
* **Gravity** is any 3-vector (m/s^2, world frame), default ``[0, 0, -9.81]``.

Conventions (SI units throughout)
---------------------------------
* World frame ``{P}``: right-handed, z up (gravity along -z by default).
* Platform frame ``{O}``: origin at the platform reference point, orientation ``R``; a pose is the
  position ``p`` of that origin and a rotation vector ``(rx, ry, rz)`` (axis times angle, rad) or a
  quaternion ``(qx, qy, qz, qw)``.
* A tension ``T >= 0`` pulls the platform towards the (effective) exit point; a slider force ``F`` acts on
  the carriage along the rail direction.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from . import robot as _r
from .argcheck import as_number
from .errors import ConfigError

ACTIVE, PASSIVE, LOCKED, STATUSES = _r.ACTIVE, _r.PASSIVE, _r.LOCKED, _r.STATUSES
MIN_LENGTH = _r.MIN_LENGTH
#: Default gravity of a spatial robot (m/s^2, world frame).
DEFAULT_GRAVITY = (0.0, 0.0, -9.81)


@dataclass(frozen=True)
class Pulley:
    """A swivelling pulley at the exit point.

    Attributes
    ----------
    radius : float
        Pulley radius (m), > 0.
    axis : ndarray, shape (3,)
        Unit swivel axis ``z_A`` (world frame): the cable arrives at the pivot point along it.
    """

    radius: float
    axis: np.ndarray


@dataclass(frozen=True)
class Platform3:
    """Rigid platform of a spatial robot.

    Attributes
    ----------
    mass : float
        kg, > 0.
    center_of_gravity : ndarray, (3,)
        m, platform frame.
    inertia : ndarray, (3, 3)
        kg m^2, about the centre of gravity, platform frame; symmetric positive definite.
    size : ndarray, (3,)
        m, bounding box centred on the platform origin (attachments must lie inside it).
    linear_damping, angular_damping : float
        N s/m and N m s/rad (simulator only).
    """

    mass: float
    center_of_gravity: np.ndarray
    inertia: np.ndarray
    size: np.ndarray
    linear_damping: float = 0.0
    angular_damping: float = 0.0


@dataclass(frozen=True)
class SpatialRobot:
    """A validated spatial r-CDPR; same attribute names as :class:`~rcdpr_ros.core.robot.Robot`.

    Build it with :func:`spatial_robot_from_dict` (or :func:`~rcdpr_ros.core.robot.load_robot`). The
    chains are :class:`~rcdpr_ros.core.robot.Chain` objects with 3-vectors (``attachment``, ``anchor``)
    and :class:`~rcdpr_ros.core.robot.Slider` objects whose ``rail`` is a :class:`~rcdpr_ros.core.robot.Rail`
    with 3-vectors (``travel`` may have zero length: a fixed exit point on a rail); ``pulleys`` holds
    one :class:`Pulley` or ``None`` per chain.
    """

    name: str
    description: str
    frame_size: tuple  # (X, Y, Z) m
    frame_center: np.ndarray  # (3,) m, world
    platform: Platform3
    chains: tuple
    pulleys: tuple
    gravity: np.ndarray  # (3,) m/s^2, world frame

    #: Degrees of freedom of the platform.
    dof = 6

    def __post_init__(self) -> None:
        _r.Robot.__post_init__(self)  # attachments, rails, limits: the planar robot's views, in 3D
        n = len(self.chains)
        radius = np.array([0.0 if p is None else p.radius for p in self.pulleys], dtype=float).reshape(n)
        axis = np.zeros((3, n))
        for i, p in enumerate(self.pulleys):
            if p is not None:
                axis[:, i] = p.axis
        for key, arr in (('pulley_radius', radius), ('pulley_axis', axis)):
            arr.setflags(write=False)
            object.__setattr__(self, key, arr)

    # ----- sizes and names: the planar robot's definitions (same chain and slider layout) ----------------
    n_cables = _r.Robot.n_cables
    n_sliders = _r.Robot.n_sliders
    cable_names = _r.Robot.cable_names
    slider_names = _r.Robot.slider_names
    slider_status = _r.Robot.slider_status
    active_sliders = _r.Robot.active_sliders
    actuator_names = _r.Robot.actuator_names
    joint_names = _r.Robot.joint_names
    home_sliders = _r.Robot.home_sliders
    #: Copy with new slider statuses (mapping name -> status, or one status per slider).
    with_slider_status = _r.Robot.with_slider_status

    @property
    def has_pulleys(self) -> bool:
        """True when some chain has a pulley."""
        return any(p is not None for p in self.pulleys)

    @property
    def frame_half(self) -> np.ndarray:
        """Half the frame size (m)."""
        return 0.5 * np.asarray(self.frame_size, dtype=float)

    @property
    def frame_bounds(self) -> np.ndarray:
        """``[[x_min, y_min, z_min], [x_max, y_max, z_max]]`` of the frame box (m, world)."""
        return np.stack([self.frame_center - self.frame_half, self.frame_center + self.frame_half])

    def home_pose(self) -> np.ndarray:
        """Frame-box centre with the identity orientation: ``(x, y, z, 0, 0, 0)``."""
        return np.concatenate([self.frame_center, np.zeros(3)])

    def with_tension_limits(self, lower: Any, upper: Any) -> 'SpatialRobot':
        """Copy with the tension range of every cable set to ``[lower, upper]`` (N, scalars or (n,))."""
        lo = np.broadcast_to(np.asarray(lower, dtype=float), (self.n_cables,))
        hi = np.broadcast_to(np.asarray(upper, dtype=float), (self.n_cables,))
        chains = []
        for k, c in enumerate(self.chains):
            lim = _r._interval([float(lo[k]), float(hi[k])], f'tension_limits[{k}]', nonneg=True)
            chains.append(dataclasses.replace(c, tension_limits=lim))
        return dataclasses.replace(self, chains=tuple(chains))


def is_spatial(robot: Any) -> bool:
    """True for a 6-DOF robot (:class:`SpatialRobot`), False for a planar one."""
    return getattr(robot, 'dof', 3) == 6


# ======================================================================================================
# YAML loading and validation
# ======================================================================================================

_F, _V, _I, _NAME, _S, _K = (_r._field, _r._vector, _r._interval, _r._name, _r._status, _r._known_keys)


def _unit(value: Any, where: str) -> np.ndarray:
    v = _V(value, where, 3)
    norm = float(np.linalg.norm(v))
    if norm < MIN_LENGTH:
        raise ConfigError(f'{where}: zero vector {v.tolist()}')
    return v / norm


def _parse_pulley(raw: Any, where: str) -> Pulley | None:
    if raw is None:
        return None
    _K(raw, ('radius', 'axis'), where)
    radius = as_number(_F(raw, 'radius', where), f'{where}.radius', nonnegative=True)
    if radius == 0.0:
        return None
    return Pulley(radius=radius, axis=_unit(_F(raw, 'axis', where, [0.0, 0.0, 1.0]), f'{where}.axis'))


def _parse_chain3(raw: Mapping, where: str) -> tuple:
    _K(raw, ('name', 'joints'), where)
    name = _NAME(_F(raw, 'name', where), f'{where}.name')
    joints = _F(raw, 'joints', where)
    if not isinstance(joints, list):
        raise ConfigError(f'{where}.joints: expected a list of joints, got {joints!r}')
    types = ''.join(_r._joint_type(j, f'{where}.joints[{k}]') for k, j in enumerate(joints))
    if types not in ('PRPR', 'RPR'):
        raise ConfigError(f'{where}.joints: joint types {types!r} must be PRPR (slider, pivot, cable, '
                          f'contact) or RPR (fixed exit point, cable, contact)')
    slider = anchor = None
    if types == 'PRPR':
        j, jw = joints[0], f'{where}.joints[0]'
        _K(j, ('name', 'type', 'status', 'force', 'mass', 'damping', 'rail'), jw)
        rail_raw = _F(j, 'rail', jw)
        _K(rail_raw, ('origin', 'direction', 'travel', 'home'), f'{jw}.rail')
        origin = _V(_F(rail_raw, 'origin', f'{jw}.rail'), f'{jw}.rail.origin', 3)
        direction = _unit(_F(rail_raw, 'direction', f'{jw}.rail'), f'{jw}.rail.direction')
        travel = _I(_F(rail_raw, 'travel', f'{jw}.rail'), f'{jw}.rail.travel')
        home = as_number(_F(rail_raw, 'home', f'{jw}.rail'), f'{jw}.rail.home')
        if not travel[0] <= home <= travel[1]:
            raise ConfigError(f'{jw}.rail.home: {home} outside travel {list(travel)}')
        slider = _r.Slider(
            name=_NAME(_F(j, 'name', jw), f'{jw}.name'),
            rail=_r.Rail(origin=origin, direction=direction, travel=travel, home=home),
            status=_S(_F(j, 'status', jw), f'{jw}.status'),
            force_limits=_I(_F(j, 'force', jw), f'{jw}.force'),
            mass=as_number(_F(j, 'mass', jw, 0.1), f'{jw}.mass', positive=True),
            damping=as_number(_F(j, 'damping', jw, 0.0), f'{jw}.damping', nonnegative=True))
        pivot_j, cable_j, contact_j, base = joints[1], joints[2], joints[3], 1
    else:
        pivot_j, cable_j, contact_j, base = joints[0], joints[1], joints[2], 0
        anchor = _V(_F(pivot_j, 'anchor', f'{where}.joints[0]'), f'{where}.joints[0].anchor', 3)
    pw = f'{where}.joints[{base}]'
    _K(pivot_j, ('name', 'type', 'status', 'pulley') + (('anchor',) if base == 0 else ()), pw)
    _K(cable_j, ('name', 'type', 'status', 'tension', 'length'), f'{where}.joints[{base + 1}]')
    _K(contact_j, ('name', 'type', 'status', 'attachment'), f'{where}.joints[{base + 2}]')
    for k, j in ((base, pivot_j), (base + 2, contact_j)):
        _S(_F(j, 'status', f'{where}.joints[{k}]', PASSIVE), f'{where}.joints[{k}].status', (PASSIVE,))
    pulley = _parse_pulley(_F(pivot_j, 'pulley', pw, None), f'{pw}.pulley')
    cw = f'{where}.joints[{base + 1}]'
    _S(_F(cable_j, 'status', cw, ACTIVE), f'{cw}.status', (ACTIVE,))
    tension = _I(_F(cable_j, 'tension', cw), f'{cw}.tension', nonneg=True)
    length = _I(_F(cable_j, 'length', cw, [1e-3, 1e3]), f'{cw}.length', nonneg=True)
    if length[1] < MIN_LENGTH:
        raise ConfigError(f'{cw}.length: zero-length cable range {list(length)}')
    tw = f'{where}.joints[{base + 2}]'
    attachment = _V(_F(contact_j, 'attachment', tw), f'{tw}.attachment', 3)
    chain = _r.Chain(name=name, cable=_NAME(_F(cable_j, 'name', cw), f'{cw}.name'),
                     pivot=_NAME(_F(pivot_j, 'name', pw), f'{pw}.name'),
                     contact=_NAME(_F(contact_j, 'name', tw), f'{tw}.name'),
                     attachment=attachment, tension_limits=tension, length_limits=length,
                     slider=slider, anchor=anchor)
    return chain, pulley


def _parse_inertia(value: Any, where: str, mass: float, size: np.ndarray) -> np.ndarray:
    if value is None:  # solid box of the platform size
        sx, sy, sz = size
        return mass / 12.0 * np.diag([sy * sy + sz * sz, sx * sx + sz * sz, sx * sx + sy * sy])
    if isinstance(value, (list, tuple)) and len(value) == 3 and not isinstance(value[0], (list, tuple)):
        inertia = np.diag(_V(value, where, 3))
    elif isinstance(value, (list, tuple)) and len(value) == 3:
        inertia = np.array([_V(row, f'{where}[{k}]', 3) for k, row in enumerate(value)])
    else:
        raise ConfigError(f'{where}: expected 3 principal values or a 3 x 3 matrix, got {value!r}')
    if not np.allclose(inertia, inertia.T, rtol=1e-9, atol=1e-12):
        raise ConfigError(f'{where}: not symmetric {inertia.tolist()}')
    eig = np.linalg.eigvalsh(inertia)
    if eig[0] <= 0:
        raise ConfigError(f'{where}: not positive definite (eigenvalues {eig.tolist()})')
    return inertia


def spatial_robot_from_dict(raw: Mapping, source: str = 'robot') -> SpatialRobot:
    """Build and validate a :class:`SpatialRobot` from a parsed YAML mapping (``dof: 6``).

    Raises
    ------
    ConfigError
        Missing fields, wrong types, ``min > max`` limits, non-unit or zero vectors, an inertia that is
        not symmetric positive definite, attachments outside the platform box, zero-length cables at
        home, duplicate joint names. The message names the field and the value.
    """
    if not isinstance(raw, Mapping):
        raise ConfigError(f'{source}: expected a mapping at top level, got {type(raw).__name__}')
    _K(raw, ('name', 'description', 'dof', 'frame', 'platform', 'gravity', 'chains'), source)
    dof = _F(raw, 'dof', source)
    if dof != 6 or isinstance(dof, bool):
        raise ConfigError(f'{source}.dof: a spatial robot has dof 6, got {dof!r}')
    name = _NAME(_F(raw, 'name', source), f'{source}.name')
    frame = _F(raw, 'frame', source)
    fw = f'{source}.frame'
    _K(frame, ('size', 'center'), fw)
    size = _V(_F(frame, 'size', fw), f'{fw}.size', 3)
    if np.any(size <= 0):
        raise ConfigError(f'{fw}.size: every side must be > 0, got {size.tolist()}')
    center = _V(_F(frame, 'center', fw, [0.0, 0.0, 0.0]), f'{fw}.center', 3)

    p = _F(raw, 'platform', source)
    pw = f'{source}.platform'
    _K(p, ('mass', 'center_of_gravity', 'inertia', 'size', 'linear_damping', 'angular_damping'), pw)
    mass = as_number(_F(p, 'mass', pw, 1.0), f'{pw}.mass', positive=True)
    psize = _V(_F(p, 'size', pw), f'{pw}.size', 3)
    if np.any(psize < 0):
        raise ConfigError(f'{pw}.size: every side must be >= 0, got {psize.tolist()}')
    cog = _V(_F(p, 'center_of_gravity', pw, [0.0, 0.0, 0.0]), f'{pw}.center_of_gravity', 3)
    inertia = _parse_inertia(_F(p, 'inertia', pw, None), f'{pw}.inertia', mass, np.maximum(psize, 1e-3))
    platform = Platform3(mass=mass, center_of_gravity=cog, inertia=inertia, size=psize,
                         linear_damping=as_number(_F(p, 'linear_damping', pw, 0.0), f'{pw}.linear_damping',
                                                  nonnegative=True),
                         angular_damping=as_number(_F(p, 'angular_damping', pw, 0.0), f'{pw}.angular_damping',
                                                   nonnegative=True))
    chains_raw = _F(raw, 'chains', source)
    if not isinstance(chains_raw, list) or len(chains_raw) < 1:
        raise ConfigError(f'{source}.chains: expected a non-empty list of chains, got {chains_raw!r}')
    parsed = [_parse_chain3(c, f'{source}.chains[{k}]') for k, c in enumerate(chains_raw)]
    chains = tuple(c for c, _ in parsed)
    pulleys = tuple(p for _, p in parsed)
    gravity = _V(_F(raw, 'gravity', source, list(DEFAULT_GRAVITY)), f'{source}.gravity', 3)

    names = [j for c in chains for j in (c.name, c.cable, c.pivot, c.contact)
             + ((c.slider.name,) if c.slider else ())]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ConfigError(f'{source}.chains: duplicate names {dup}')
    # Exit points may not coincide at home; attachments may (IPAnema pairs two cables per platform corner).
    home = np.array([c.slider.rail.point(c.slider.rail.home) if c.slider else c.anchor for c in chains])
    for a in range(len(chains)):
        for b in range(a + 1, len(chains)):
            if np.linalg.norm(home[a] - home[b]) < MIN_LENGTH:
                raise ConfigError(f'{source}.chains[{a}] and chains[{b}]: coincident exit point at home '
                                  f'{home[a].tolist()}')
    half = psize / 2 + 1e-9
    lo, hi = center - size / 2 - 1e-9, center + size / 2 + 1e-9
    for k, c in enumerate(chains):
        if np.any(np.abs(c.attachment) > half):
            raise ConfigError(f'{source}.chains[{k}]: attachment {c.attachment.tolist()} outside the '
                              f'{psize.tolist()} m platform box')
        if np.any(home[k] < lo) or np.any(home[k] > hi):
            raise ConfigError(f'{source}.chains[{k}]: exit point at home {home[k].tolist()} outside the frame '
                              f'box {lo.tolist()} .. {hi.tolist()}')
    return SpatialRobot(name=name, description=str(raw.get('description', '')).strip(),
                        frame_size=tuple(float(v) for v in size), frame_center=center, platform=platform,
                        chains=chains, pulleys=pulleys, gravity=gravity)


def spatial_robot_to_dict(robot: SpatialRobot) -> dict:
    """The YAML mapping of a spatial robot (inverse of :func:`spatial_robot_from_dict`)."""
    def vec(v: Any) -> list:
        return [float(x) for x in np.asarray(v, dtype=float)]

    chains = []
    for c, pulley in zip(robot.chains, robot.pulleys):
        pivot: dict = {'name': c.pivot, 'type': 'R', 'status': PASSIVE}
        joints = []
        if c.slider is not None:
            s = c.slider
            joints.append({'name': s.name, 'type': 'P', 'status': s.status, 'force': vec(s.force_limits),
                           'mass': float(s.mass), 'damping': float(s.damping),
                           'rail': {'origin': vec(s.rail.origin), 'direction': vec(s.rail.direction),
                                    'travel': vec(s.rail.travel), 'home': float(s.rail.home)}})
        else:
            pivot['anchor'] = vec(c.anchor)
        if pulley is not None:
            pivot['pulley'] = {'radius': float(pulley.radius), 'axis': vec(pulley.axis)}
        joints += [pivot,
                   {'name': c.cable, 'type': 'P', 'status': ACTIVE, 'tension': vec(c.tension_limits),
                    'length': vec(c.length_limits)},
                   {'name': c.contact, 'type': 'R', 'status': PASSIVE, 'attachment': vec(c.attachment)}]
        chains.append({'name': c.name, 'joints': joints})
    pl = robot.platform
    return {'name': robot.name, 'description': robot.description, 'dof': 6,
            'frame': {'size': vec(robot.frame_size), 'center': vec(robot.frame_center)},
            'platform': {'mass': float(pl.mass), 'center_of_gravity': vec(pl.center_of_gravity),
                         'inertia': [vec(row) for row in pl.inertia], 'size': vec(pl.size),
                         'linear_damping': float(pl.linear_damping),
                         'angular_damping': float(pl.angular_damping)},
            'gravity': vec(robot.gravity), 'chains': chains}
