r"""Robot description: a planar r-CDPR as data, loaded and validated from YAML.

A robot is a rectangular platform held by ``n`` chains. Each chain is an ordered list of joints
from the frame to the platform:

``P R P R`` (PRPR)
    slider (prismatic joint on a rail) -> pivot (revolute at the cable exit point) ->
    cable (prismatic joint: the cable length) -> contact (revolute at the platform attachment).
``R P R`` (RPR)
    a fixed exit point (``anchor``) -> cable -> contact.

Each joint has a ``status``: ``active`` (actuated, force within its limits), ``passive`` (zero force,
free motion) or ``locked`` (brake: unbounded reaction, no motion). Revolute joints are passive; cables
are active; sliders may be any of the three.

Conventions (SI units throughout)
---------------------------------
* World frame ``{P}``: planar, x right, y up, origin at the frame centre.
* Platform frame ``{O}``: origin at the platform centre, rotated by ``phi`` about z.
* A slider position ``s`` (m) is the coordinate along its rail: exit point ``a = origin + s * direction``.
* Cable tension ``T >= 0`` (N) pulls the platform towards the exit point.
* Slider force ``F`` (N) is the actuator force along the rail direction on the slider carriage.

The YAML layout is documented in ``config/robots/README.md``; :func:`load_robot` raises
:class:`~rcdpr_ros.core.errors.ConfigError` naming the offending field and value.
"""
from __future__ import annotations

import dataclasses
import os
import re
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np
import yaml

from .argcheck import as_number
from .errors import ConfigError

#: Joint status values.
ACTIVE, PASSIVE, LOCKED = 'active', 'passive', 'locked'
STATUSES = (ACTIVE, PASSIVE, LOCKED)
#: Smallest admissible geometric length (m): shorter rails, cables or platforms are degenerate.
MIN_LENGTH = 1e-6
#: Largest robot file read (bytes): a description is a few kB; anything near this is not one.
MAX_ROBOT_FILE_BYTES = 1 << 20
#: Deepest nesting of YAML collections in a robot file (a bundled robot uses 6).
MAX_ROBOT_NESTING = 16
#: Degrees of freedom of a planar platform; full constraint by cables needs at least ``dof + 1`` of them.
PLANAR_DOF = 3
#: Characters allowed in a robot name (it becomes part of file names).
ROBOT_NAME_PATTERN = re.compile(r'[A-Za-z0-9_-]{1,64}')


@dataclass(frozen=True)
class Rail:
    """A straight slider rail in the world frame.

    Attributes
    ----------
    origin : ndarray, shape (2,)
        Point of the rail at slider coordinate 0 (m, world frame).
    direction : ndarray, shape (2,)
        Unit vector of increasing slider coordinate (world frame).
    travel : tuple of float
        ``(s_min, s_max)`` admissible slider coordinates (m), end stops.
    home : float
        Slider coordinate at home (m), inside ``travel``.
    """

    origin: np.ndarray
    direction: np.ndarray
    travel: tuple
    home: float

    def point(self, s: Any) -> np.ndarray:
        """Exit point(s) at slider coordinate(s) ``s`` (m); shape ``(..., 2)``."""
        s = np.asarray(s, dtype=float)
        return self.origin + s[..., None] * self.direction


@dataclass(frozen=True)
class Slider:
    """An actuated, passive or lockable carriage on a rail (the first P joint of a PRPR chain)."""

    name: str
    rail: Rail
    status: str
    force_limits: tuple  # (F_min, F_max), N
    mass: float  # kg, carriage mass (used by slider equilibrium when accelerating, and by the sim)
    damping: float  # N s/m, viscous friction on the rail (sim only)


@dataclass(frozen=True)
class Chain:
    """One kinematic chain from the frame to the platform.

    Attributes
    ----------
    name : str
        Chain name (e.g. ``chain1``).
    cable : str
        Joint name of the cable (the actuated P joint), used in ``joint_states``.
    pivot, contact : str
        Names of the passive revolutes at the exit point and at the platform.
    attachment : ndarray, shape (2,)
        Cable attachment point on the platform (m, platform frame).
    tension_limits : tuple
        ``(T_min, T_max)`` in N, ``0 <= T_min <= T_max``.
    length_limits : tuple
        ``(l_min, l_max)`` admissible cable lengths in m.
    slider : Slider or None
        The slider carrying the exit point; ``None`` for a fixed exit point.
    anchor : ndarray or None, shape (2,)
        Fixed exit point (m, world frame) when ``slider`` is ``None``.
    """

    name: str
    cable: str
    pivot: str
    contact: str
    attachment: np.ndarray
    tension_limits: tuple
    length_limits: tuple
    slider: Slider | None = None
    anchor: np.ndarray | None = None


@dataclass(frozen=True)
class Platform:
    """Rigid rectangular platform (dynamics are used by the simulator only)."""

    width: float  # m, along platform x
    height: float  # m, along platform y
    mass: float  # kg
    inertia: float  # kg m^2 about z through the centre
    linear_damping: float  # N s/m
    angular_damping: float  # N m s/rad


@dataclass(frozen=True)
class Robot:
    """A validated planar r-CDPR.

    Use :func:`load_robot` or :func:`robot_from_dict`; derived arrays are precomputed for speed.
    The ``sliders`` of a robot are the chains' sliders in chain order (chains without one are skipped).
    """

    name: str
    description: str
    frame_size: tuple  # (width, height) m, frame rectangle centred on the world origin
    platform: Platform
    chains: tuple
    gravity: np.ndarray  # (2,) m/s^2, world frame

    # ----- derived views (computed in __post_init__) -------------------------------------------------
    def __post_init__(self) -> None:
        n = len(self.chains)
        slider_chains = tuple(i for i, c in enumerate(self.chains) if c.slider is not None)
        object.__setattr__(self, 'slider_chains', slider_chains)
        dim = len(self.chains[0].attachment) if n else 2  # 2 (planar), 3 for a SpatialRobot
        attach = np.array([c.attachment for c in self.chains], dtype=float).T.reshape(dim, n)
        object.__setattr__(self, 'attachments', attach)
        rail_o = np.zeros((dim, n))
        rail_d = np.zeros((dim, n))
        for i, c in enumerate(self.chains):
            if c.slider is None:
                rail_o[:, i] = c.anchor
            else:
                rail_o[:, i] = c.slider.rail.origin
                rail_d[:, i] = c.slider.rail.direction
        object.__setattr__(self, 'rail_origins', rail_o)
        object.__setattr__(self, 'rail_directions', rail_d)
        tl = np.array([c.tension_limits for c in self.chains], dtype=float).reshape(n, 2)
        object.__setattr__(self, 'tension_min', tl[:, 0].copy())
        object.__setattr__(self, 'tension_max', tl[:, 1].copy())
        ll = np.array([c.length_limits for c in self.chains], dtype=float).reshape(n, 2)
        object.__setattr__(self, 'length_min', ll[:, 0].copy())
        object.__setattr__(self, 'length_max', ll[:, 1].copy())
        sl = [self.chains[i].slider for i in slider_chains]
        fl = np.array([s.force_limits for s in sl], dtype=float).reshape(len(sl), 2)
        object.__setattr__(self, 'slider_force_min', fl[:, 0].copy())
        object.__setattr__(self, 'slider_force_max', fl[:, 1].copy())
        tr = np.array([s.rail.travel for s in sl], dtype=float).reshape(len(sl), 2)
        object.__setattr__(self, 'slider_travel_min', tr[:, 0].copy())
        object.__setattr__(self, 'slider_travel_max', tr[:, 1].copy())
        object.__setattr__(self, 'slider_home', np.array([s.rail.home for s in sl], dtype=float))
        object.__setattr__(self, 'slider_mass', np.array([s.mass for s in sl], dtype=float))
        for arr in ('attachments', 'rail_origins', 'rail_directions', 'tension_min', 'tension_max',
                    'length_min', 'length_max', 'slider_force_min', 'slider_force_max',
                    'slider_travel_min', 'slider_travel_max', 'slider_home', 'slider_mass'):
            getattr(self, arr).setflags(write=False)

    # ----- sizes and names ---------------------------------------------------------------------------
    @property
    def n_cables(self) -> int:
        """Number of cables (= chains)."""
        return len(self.chains)

    @property
    def n_sliders(self) -> int:
        """Number of sliders (chains with a rail), whatever their status."""
        return len(self.slider_chains)

    @cached_property
    def cable_names(self) -> tuple:
        """Cable names, in chain order."""
        return tuple(c.cable for c in self.chains)

    @cached_property
    def slider_names(self) -> tuple:
        """Slider names, in slider order."""
        return tuple(self.chains[i].slider.name for i in self.slider_chains)

    @cached_property
    def slider_status(self) -> tuple:
        """Status of each slider, in slider order."""
        return tuple(self.chains[i].slider.status for i in self.slider_chains)

    @cached_property
    def active_sliders(self) -> tuple:
        """Indices (into the slider list) of the active sliders."""
        return tuple(j for j, s in enumerate(self.slider_status) if s == ACTIVE)

    @cached_property
    def actuator_names(self) -> tuple:
        """Actuated joints in command order: every cable, then every *active* slider."""
        return self.cable_names + tuple(self.slider_names[j] for j in self.active_sliders)

    @cached_property
    def joint_names(self) -> tuple:
        """Measured joints in ``joint_states`` order: every slider, then every cable."""
        return self.slider_names + self.cable_names

    @property
    def frame_half(self) -> np.ndarray:
        """Half the frame size (m)."""
        return 0.5 * np.asarray(self.frame_size, dtype=float)

    # ----- modification --------------------------------------------------------------------------------
    def with_slider_status(self, status: Mapping[str, str] | Sequence[str]) -> 'Robot':
        """Copy of the robot with new slider statuses.

        Parameters
        ----------
        status : mapping name -> status, or sequence of statuses in slider order.
        """
        if isinstance(status, str):
            raise ConfigError(f'slider_status: expected a mapping name -> status or a sequence of '
                              f'{self.n_sliders} statuses, got the string {status!r}')
        if isinstance(status, Mapping):
            unknown = set(status) - set(self.slider_names)
            if unknown:
                raise ConfigError(f'slider_status: unknown slider name(s) {sorted(unknown)}; '
                                  f'sliders are {list(self.slider_names)}')
            new = [status.get(n, s) for n, s in zip(self.slider_names, self.slider_status)]
        else:
            try:
                new = list(status)
            except TypeError:
                raise ConfigError(f'slider_status: expected a mapping name -> status or a sequence of '
                                  f'{self.n_sliders} statuses, got {type(status).__name__} {status!r}') from None
            if len(new) != self.n_sliders:
                raise ConfigError(f'slider_status: expected {self.n_sliders} entries, got {len(new)}')
        for name, s in zip(self.slider_names, new):
            if s not in STATUSES:
                raise ConfigError(f'slider_status[{name}]: {s!r} is not one of {STATUSES}')
        chains = list(self.chains)
        for j, i in enumerate(self.slider_chains):
            chains[i] = dataclasses.replace(chains[i], slider=dataclasses.replace(chains[i].slider,
                                                                                  status=new[j]))
        return dataclasses.replace(self, chains=tuple(chains))

    def home_sliders(self) -> np.ndarray:
        """Slider positions at home, shape ``(n_sliders,)``."""
        return np.array(self.slider_home)


# ======================================================================================================
# YAML loading and validation
# ======================================================================================================

def _known_keys(d: Any, allowed: Iterable[str], where: str) -> None:
    """Reject unknown keys: a typo in an optional field must not silently fall back to its default."""
    if isinstance(d, Mapping):
        unknown = sorted(str(k) for k in d if k not in set(allowed))
        if unknown:
            raise ConfigError(f'{where}: unknown field(s) {unknown}; allowed: {sorted(allowed)}')


def _field(d: Mapping, key: str, where: str, default: Any = ..., ) -> Any:
    if not isinstance(d, Mapping):
        raise ConfigError(f'{where}: expected a mapping, got {type(d).__name__} {d!r}')
    if key not in d:
        if default is ...:
            raise ConfigError(f'{where}.{key}: missing required field')
        return default
    return d[key]


def _vector(value: Any, where: str, size: int = 2) -> np.ndarray:
    if not isinstance(value, (list, tuple)) or len(value) != size:
        raise ConfigError(f'{where}: expected a list of {size} numbers, got {value!r}')
    return np.array([as_number(v, f'{where}[{k}]') for k, v in enumerate(value)], dtype=float)


def _interval(value: Any, where: str, *, nonneg: bool = False) -> tuple:
    lo, hi = _vector(value, where, 2)
    if lo > hi:
        raise ConfigError(f'{where}: min {lo} > max {hi}')
    if nonneg and lo < 0:
        raise ConfigError(f'{where}: min must be >= 0, got {lo}')
    return (float(lo), float(hi))


def _name(value: Any, where: str) -> str:
    if not isinstance(value, str) or not value.strip():
        raise ConfigError(f'{where}: expected a non-empty string, got {type(value).__name__} {value!r}')
    if ',' in value or ':' in value:
        raise ConfigError(f"{where}: {value!r} contains ',' or ':', the separators of the labelled ROS "
                          f"messages (e.g. 'cols:cable1,cable2')")
    return value


def _robot_name(value: Any, where: str) -> str:
    """A robot name: 1-64 of ``[A-Za-z0-9_-]`` (it is used in file names, so no path characters)."""
    _name(value, where)
    if not ROBOT_NAME_PATTERN.fullmatch(value):
        raise ConfigError(f'{where}: {value!r} is not a robot name: use 1-64 letters, digits, "_" or "-" '
                          f'(it becomes part of file names)')
    return value


def _check_constrainable(n_chains: int, dof: int, where: str) -> None:
    """Refuse robots whose cables cannot fully constrain the platform (fewer than ``dof + 1`` chains).

    Cables only pull: holding ``dof`` degrees of freedom against any wrench needs at least ``dof + 1``.
    """
    if n_chains < dof + 1:
        raise ConfigError(f'{where}: {n_chains} chain(s) cannot fully constrain a {dof}-DOF platform '
                          f'(cables only pull: at least {dof + 1} are needed)')


def _status(value: Any, where: str, allowed: Iterable[str] = STATUSES) -> str:
    allowed = tuple(allowed)
    if value not in allowed:
        raise ConfigError(f'{where}: {value!r} is not one of {allowed}')
    return value


def _joint_type(joint: Mapping, where: str) -> str:
    t = _field(joint, 'type', where)
    if t not in ('P', 'R'):
        raise ConfigError(f'{where}.type: {t!r} is not P or R')
    return t


def _parse_chain(raw: Mapping, where: str) -> Chain:
    _known_keys(raw, ('name', 'joints'), where)
    name = _name(_field(raw, 'name', where), f'{where}.name')
    joints = _field(raw, 'joints', where)
    if not isinstance(joints, list):
        raise ConfigError(f'{where}.joints: expected a list of joints, got {joints!r}')
    types = ''.join(_joint_type(j, f'{where}.joints[{k}]') for k, j in enumerate(joints))
    if types not in ('PRPR', 'RPR'):
        raise ConfigError(f'{where}.joints: joint types {types!r} must be PRPR (slider, pivot, cable, '
                          f'contact) or RPR (fixed exit point, cable, contact)')
    slider = None
    anchor = None
    if types == 'PRPR':
        j = joints[0]
        jw = f'{where}.joints[0]'
        _known_keys(j, ('name', 'type', 'status', 'force', 'mass', 'damping', 'rail'), jw)
        rail_raw = _field(j, 'rail', jw)
        _known_keys(rail_raw, ('origin', 'direction', 'travel', 'home'), f'{jw}.rail')
        origin = _vector(_field(rail_raw, 'origin', f'{jw}.rail'), f'{jw}.rail.origin')
        direction = _vector(_field(rail_raw, 'direction', f'{jw}.rail'), f'{jw}.rail.direction')
        norm = float(np.hypot(*direction))
        if norm < MIN_LENGTH:
            raise ConfigError(f'{jw}.rail.direction: zero vector {direction.tolist()}')
        travel = _interval(_field(rail_raw, 'travel', f'{jw}.rail'), f'{jw}.rail.travel')
        if travel[1] - travel[0] < MIN_LENGTH:
            raise ConfigError(f'{jw}.rail.travel: degenerate rail {list(travel)} (length < {MIN_LENGTH} m)')
        home = as_number(_field(rail_raw, 'home', f'{jw}.rail'), f'{jw}.rail.home')
        if not travel[0] <= home <= travel[1]:
            raise ConfigError(f'{jw}.rail.home: {home} outside travel {list(travel)}')
        slider = Slider(
            name=_name(_field(j, 'name', jw), f'{jw}.name'),
            rail=Rail(origin=origin, direction=direction / norm, travel=travel, home=home),
            status=_status(_field(j, 'status', jw), f'{jw}.status'),
            force_limits=_interval(_field(j, 'force', jw), f'{jw}.force'),
            mass=as_number(_field(j, 'mass', jw, 0.1), f'{jw}.mass', positive=True),
            damping=as_number(_field(j, 'damping', jw, 0.0), f'{jw}.damping', nonnegative=True),
        )
        pivot_j, cable_j, contact_j, base = joints[1], joints[2], joints[3], 1
    else:
        pivot_j, cable_j, contact_j, base = joints[0], joints[1], joints[2], 0
        anchor = _vector(_field(pivot_j, 'anchor', f'{where}.joints[0]'), f'{where}.joints[0].anchor')
    _known_keys(pivot_j, ('name', 'type', 'status') + (('anchor',) if base == 0 else ()),
                f'{where}.joints[{base}]')
    _known_keys(cable_j, ('name', 'type', 'status', 'tension', 'length'), f'{where}.joints[{base + 1}]')
    _known_keys(contact_j, ('name', 'type', 'status', 'attachment'), f'{where}.joints[{base + 2}]')
    for k, j in ((base, pivot_j), (base + 2, contact_j)):
        _status(_field(j, 'status', f'{where}.joints[{k}]', PASSIVE), f'{where}.joints[{k}].status',
                (PASSIVE,))
    cw = f'{where}.joints[{base + 1}]'
    _status(_field(cable_j, 'status', cw, ACTIVE), f'{cw}.status', (ACTIVE,))
    tension = _interval(_field(cable_j, 'tension', cw), f'{cw}.tension', nonneg=True)
    length = _interval(_field(cable_j, 'length', cw, [1e-3, 1e3]), f'{cw}.length', nonneg=True)
    if length[1] < MIN_LENGTH:
        raise ConfigError(f'{cw}.length: zero-length cable range {list(length)}')
    attachment = _vector(_field(contact_j, 'attachment', f'{where}.joints[{base + 2}]'),
                         f'{where}.joints[{base + 2}].attachment')
    return Chain(name=name, cable=_name(_field(cable_j, 'name', cw), f'{cw}.name'),
                 pivot=_name(_field(pivot_j, 'name', f'{where}.joints[{base}]'), f'{where}.joints[{base}].name'),
                 contact=_name(_field(contact_j, 'name', f'{where}.joints[{base + 2}]'),
                               f'{where}.joints[{base + 2}].name'),
                 attachment=attachment, tension_limits=tension, length_limits=length,
                 slider=slider, anchor=anchor)


def robot_from_dict(raw: Mapping, source: str = 'robot') -> Robot:
    """Build and validate a :class:`Robot` from a parsed YAML mapping.

    Raises
    ------
    ConfigError
        Missing fields, wrong types, ``min > max`` limits, degenerate geometry (coincident exit
        points or attachments, zero-size platform, duplicate joint names). The message names the field.
    """
    if not isinstance(raw, Mapping):
        raise ConfigError(f'{source}: expected a mapping at top level, got {type(raw).__name__}')
    _known_keys(raw, ('name', 'description', 'frame', 'platform', 'gravity', 'chains'), source)
    name = _robot_name(_field(raw, 'name', source), f'{source}.name')
    frame = _field(raw, 'frame', source)
    _known_keys(frame, ('width', 'height'), f'{source}.frame')
    frame_size = (as_number(_field(frame, 'width', f'{source}.frame'), f'{source}.frame.width', positive=True),
                  as_number(_field(frame, 'height', f'{source}.frame'), f'{source}.frame.height', positive=True))
    p = _field(raw, 'platform', source)
    _known_keys(p, ('width', 'height', 'mass', 'inertia', 'linear_damping', 'angular_damping'), f'{source}.platform')
    pw = f'{source}.platform'
    width = as_number(_field(p, 'width', pw), f'{pw}.width', positive=True)
    height = as_number(_field(p, 'height', pw), f'{pw}.height', positive=True)
    mass = as_number(_field(p, 'mass', pw, 1.0), f'{pw}.mass', positive=True)
    # (products, not **: a float power overflows with an exception, a product gives inf, rejected below)
    inertia = as_number(_field(p, 'inertia', pw, mass * (width * width + height * height) / 12.0),
                        f'{pw}.inertia', positive=True)
    platform = Platform(width=width, height=height, mass=mass, inertia=inertia,
                        linear_damping=as_number(_field(p, 'linear_damping', pw, 0.0), f'{pw}.linear_damping',
                                                 nonnegative=True),
                        angular_damping=as_number(_field(p, 'angular_damping', pw, 0.0),
                                                  f'{pw}.angular_damping', nonnegative=True))
    chains_raw = _field(raw, 'chains', source)
    if not isinstance(chains_raw, list) or len(chains_raw) < 1:
        raise ConfigError(f'{source}.chains: expected a non-empty list of chains, got {chains_raw!r}')
    chains = tuple(_parse_chain(c, f'{source}.chains[{k}]') for k, c in enumerate(chains_raw))
    _check_constrainable(len(chains), PLANAR_DOF, f'{source}.chains')
    gravity = _vector(_field(raw, 'gravity', source, [0.0, 0.0]), f'{source}.gravity')

    names = [j for c in chains for j in (c.name, c.cable, c.pivot, c.contact)
             + ((c.slider.name,) if c.slider else ())]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ConfigError(f'{source}.chains: duplicate names {dup}')
    # Degenerate geometry: coincident attachments, or exit points that coincide at home.
    att = np.array([c.attachment for c in chains])
    home = np.array([c.slider.rail.point(c.slider.rail.home) if c.slider else c.anchor for c in chains])
    for label, pts in (('attachment', att), ('exit point at home', home)):
        for a in range(len(chains)):
            for b in range(a + 1, len(chains)):
                if np.hypot(*(pts[a] - pts[b])) < MIN_LENGTH:
                    raise ConfigError(f'{source}.chains[{a}] and chains[{b}]: coincident {label} '
                                      f'{pts[a].tolist()}')
    for k, c in enumerate(chains):
        if abs(c.attachment[0]) > width / 2 + 1e-9 or abs(c.attachment[1]) > height / 2 + 1e-9:
            raise ConfigError(f'{source}.chains[{k}]: attachment {c.attachment.tolist()} outside the '
                              f'{width} x {height} m platform')
        if np.hypot(*(home[k] - c.attachment)) < MIN_LENGTH:
            raise ConfigError(f'{source}.chains[{k}]: zero-length cable at home (exit point equals '
                              f'attachment {c.attachment.tolist()})')
    return Robot(name=name, description=str(raw.get('description', '')).strip(), frame_size=frame_size,
                 platform=platform, chains=chains, gravity=gravity)


def robot_search_path() -> list:
    """Folders searched for ``NAME.yaml`` by :func:`load_robot`, in order.

    ``$RCDPR_ROBOT_PATH`` (``os.pathsep``-separated), the installed ``share/rcdpr_ros/config/robots``
    (colcon or pip), then the source tree's ``config/robots``.
    """
    paths = [Path(p) for p in os.environ.get('RCDPR_ROBOT_PATH', '').split(os.pathsep) if p]
    try:  # colcon install: ament index
        from ament_index_python.packages import get_package_share_directory  # type: ignore
        paths.append(Path(get_package_share_directory('rcdpr_ros')) / 'config' / 'robots')
    except Exception:  # noqa: BLE001 - ament_index is optional (pip install)
        pass
    import sys
    paths.append(Path(sys.prefix) / 'share' / 'rcdpr_ros' / 'config' / 'robots')
    paths.append(Path(__file__).resolve().parents[2] / 'config' / 'robots')
    return paths


def resolve_robot_path(robot: str | os.PathLike) -> Path:
    """Path of a robot file given a path or a bare name such as ``paper_4rpr``."""
    if not isinstance(robot, (str, os.PathLike)):
        raise ConfigError(f'robot: expected a robot name or a YAML path, got {type(robot).__name__} {robot!r}')
    p = Path(robot)
    if p.suffix in ('.yaml', '.yml') and p.is_file():
        return p
    if p.suffix in ('.yaml', '.yml') and p.parent != Path('.'):
        raise ConfigError(f'robot: file {str(p)!r} does not exist')
    for folder in robot_search_path():
        cand = folder / (p.name if p.suffix else f'{p.name}.yaml')
        if cand.is_file():
            return cand
    known = sorted({f.stem for d in robot_search_path() if d.is_dir() for f in d.glob('*.yaml')})
    raise ConfigError(f'robot: {str(robot)!r} is neither a file nor a known robot; known robots: {known}')


class _RobotYamlLoader(yaml.SafeLoader):
    """Safe YAML loader for robot files: no aliases or anchors, no duplicate keys, bounded nesting.

    Aliases are refused as soon as the parser meets one, so an alias bomb (a few lines expanding to
    billions of nodes) costs microseconds, not minutes.
    """

    def __init__(self, stream: str, source: str):
        super().__init__(stream)
        self._source = source
        self._depth = 0

    def _where(self, mark: Any) -> str:
        return f'robot file {self._source}, line {mark.line + 1}' if mark is not None else f'robot file {self._source}'

    def compose_node(self, parent: Any, index: Any) -> Any:
        event = self.peek_event()
        if isinstance(event, yaml.AliasEvent):
            raise ConfigError(f'{self._where(event.start_mark)}: YAML alias *{event.anchor} is not allowed '
                              f'in a robot file (write the value out)')
        anchor = getattr(event, 'anchor', None)
        if anchor is not None:
            raise ConfigError(f'{self._where(event.start_mark)}: YAML anchor &{anchor} is not allowed in a '
                              f'robot file (write the value out)')
        nested = isinstance(event, (yaml.SequenceStartEvent, yaml.MappingStartEvent))
        if nested:
            self._depth += 1
            if self._depth > MAX_ROBOT_NESTING:
                raise ConfigError(f'{self._where(event.start_mark)}: nesting deeper than {MAX_ROBOT_NESTING} '
                                  f'levels')
        try:
            return super().compose_node(parent, index)
        finally:
            if nested:
                self._depth -= 1

    def construct_mapping(self, node: Any, deep: bool = False) -> Any:
        seen: dict = {}
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=True)
            try:
                first = seen.setdefault(key, key_node.start_mark)
            except TypeError:  # an unhashable key: let the base class report it
                continue
            if first is not key_node.start_mark:
                raise ConfigError(f'{self._where(key_node.start_mark)}: duplicate key {key!r} (first at line '
                                  f'{first.line + 1}); a repeated key would silently win')
        return super().construct_mapping(node, deep=deep)


def parse_robot_yaml(text: str, source: str = 'robot') -> Any:
    """Parse the text of a robot file with :class:`_RobotYamlLoader` (see :func:`load_robot`).

    A description with ``dof: 6`` is a spatial robot (:mod:`rcdpr_ros.core.spatial`), a ``.wcrfx``
    path a WireX design (:mod:`rcdpr_ros.core.wirex`); both return a ``SpatialRobot``.

    Raises
    ------
    ConfigError
        Too large, not valid YAML, an alias or anchor, a duplicate key, or nesting deeper than
        :data:`MAX_ROBOT_NESTING`; the message names the file and the line.
    """
    size = len(text.encode('utf-8', 'surrogatepass')) if len(text) <= MAX_ROBOT_FILE_BYTES else len(text)
    if size > MAX_ROBOT_FILE_BYTES:
        raise ConfigError(f'robot file {source}: {size} bytes is larger than the limit of '
                          f'{MAX_ROBOT_FILE_BYTES} bytes')
    loader = _RobotYamlLoader(text, source)
    try:
        return loader.get_single_data()
    except yaml.YAMLError as exc:
        raise ConfigError(f'robot file {source}: not valid YAML ({exc})') from exc
    finally:
        loader.dispose()


def load_robot(robot: str | os.PathLike) -> Robot:
    """Load and validate a robot from a YAML file path or a bundled robot name.

    The file is refused before parsing when it is larger than :data:`MAX_ROBOT_FILE_BYTES` (1 MiB), and
    while parsing on the first YAML alias or anchor, duplicate key, or nesting deeper than
    :data:`MAX_ROBOT_NESTING`.

    Raises
    ------
    ConfigError
        Unknown robot, unreadable or refused YAML, or an invalid description (the message names the
        field).
    """
    if isinstance(robot, (str, os.PathLike)) and Path(robot).suffix == '.wcrfx':  # a WireX design
        from .wirex import load_wcrfx
        return load_wcrfx(robot)
    path = resolve_robot_path(robot)
    try:
        with path.open('rb') as f:
            data = f.read(MAX_ROBOT_FILE_BYTES + 1)
    except OSError as exc:
        raise ConfigError(f'robot file {path.name}: cannot be read ({exc.strerror or exc})') from exc
    if len(data) > MAX_ROBOT_FILE_BYTES:
        raise ConfigError(f'robot file {path.name}: larger than the limit of {MAX_ROBOT_FILE_BYTES} bytes')
    try:
        text = data.decode('utf-8')
    except UnicodeDecodeError as exc:
        raise ConfigError(f'robot file {path.name}: not UTF-8 text ({exc.reason} at byte {exc.start})') from exc
    raw = parse_robot_yaml(text, path.name)
    if isinstance(raw, Mapping) and 'dof' in raw:  # a spatial (6-DOF) description
        from .spatial import spatial_robot_from_dict
        return spatial_robot_from_dict(raw, source=path.stem)
    return robot_from_dict(raw, source=path.stem)
