r"""Import of WireX robot files (``.wcrfx``, XML) as spatial r-CDPRs.

WireX (Andreas Pott's cable-robot library, WireLib's model writer) stores a design as::

    <models>
      <robot name=.. motionpattern="3R3T">
        <geometry>
          <chain id=.. winchtype=..>
            <base x y z a11..a33 radius/>      exit point, base frame (columns a_1j, a_2j, a_3j), pulley radius
            <platform x y z a11..a33/>          attachment point (platform frame)
          </chain> ...
        </geometry>
        <platform mass=..> <inertiatensor Ixx.. /> <centerofgravity x y z/> </platform>
        <application min_cable_load max_cable_load .. />       (optional)
      </robot>
      <cable minimum_load max_length .. />                      (optional)
      <winch name=..> <cable f_max l_min .. /> ... </winch>     (optional, several)
    </models>

Mapping to :class:`~rcdpr_ros.core.spatial.SpatialRobot`
---------------------------------------------------------
* every chain is an ``RPR`` chain with a fixed exit point at ``base`` (WireX has no rails);
* ``radius > 0`` adds a pulley whose swivel axis is the third column ``(a13, a23, a33)`` of the base frame;
* tensions: ``[minimum_load, f_max]`` of the ``<cable>`` element and of the chain's ``winchtype``;
  a winch type the file does not define falls back to the ``<application>``'s
  ``[min_cable_load, max_cable_load]``; cable lengths ``[l_min, max_length]`` when given (0 = unset);
* platform mass and centre of gravity as given; the inertia tensor's missing entries: off-diagonal 0,
  a missing diagonal entry equal to the mean of the given diagonal ones (WireX files often give ``Ixx``
  only); the frame box is the bounding box of the exit points (padded by 1 % on flat sides), gravity
  ``(0, 0, -9.81)``.

A file is refused (:class:`~rcdpr_ros.core.errors.ConfigError` naming the file and the feature) when
its motion pattern is not ``3R3T``, when every point lies in one plane (a planar design declared
spatial), when no tension range can be found for a chain (an undefined winch type and no application
limits), when ``f_max <= 0``, when a platform rotation is not the identity (attachment frames carry no
meaning for a point attachment, so a non-identity one is reported rather than dropped), or when the
XML is malformed.
"""
from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any, Callable

import numpy as np

from .errors import ConfigError
from .spatial import DEFAULT_GRAVITY, SpatialRobot, spatial_robot_from_dict, spatial_robot_to_dict

#: Motion patterns the importer accepts.
SUPPORTED_MOTION_PATTERNS = ('3R3T',)
_ROT_KEYS = ('a11', 'a21', 'a31', 'a12', 'a22', 'a32', 'a13', 'a23', 'a33')


def wirex_search_dir() -> Path:
    """Folder of the shared WireX designs: ``$RCDPR_WIREX_DIR``, else ``../shared/robots/wirex`` from the
    project root (the first such folder beside the root or one of its ancestors, so a checkout in a
    subfolder finds it too)."""
    env = os.environ.get('RCDPR_WIREX_DIR')
    if env:
        return Path(env)
    root = Path(__file__).resolve().parents[2]
    for parent in root.parents:
        cand = parent / 'shared' / 'robots' / 'wirex'
        if cand.is_dir():
            return cand
    return root.parent / 'shared' / 'robots' / 'wirex'


def _num(elem: ET.Element, key: str, where: str, default: Any = ...) -> float:
    raw = elem.get(key)
    if raw is None:
        if default is ...:
            raise ConfigError(f'{where}: missing attribute {key!r}')
        return default
    try:
        v = float(raw)
    except ValueError:
        raise ConfigError(f'{where}.{key}: not a number {raw!r}') from None
    if not math.isfinite(v):
        raise ConfigError(f'{where}.{key}: must be finite, got {raw!r}')
    return v


def _point(elem: ET.Element, where: str) -> np.ndarray:
    return np.array([_num(elem, k, where) for k in ('x', 'y', 'z')])


def _rotation(elem: ET.Element, where: str) -> np.ndarray:
    vals = [_num(elem, k, where, None) for k in _ROT_KEYS]
    if all(v is None for v in vals):
        return np.eye(3)
    if any(v is None for v in vals):
        raise ConfigError(f'{where}: incomplete rotation matrix (a11..a33)')
    return np.array(vals).reshape(3, 3).T  # a_ij: row i, column j; listed column by column


def wcrfx_to_dict(path: str | os.PathLike) -> dict:
    """The spatial YAML mapping (``dof: 6``) of a WireX ``.wcrfx`` file; raises ConfigError with the reason."""
    path = Path(path)
    src = path.name
    if not path.is_file():
        raise ConfigError(f'robot: WireX file {str(path)!r} does not exist')
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise ConfigError(f'{src}: not valid XML ({exc})') from exc
    robot = root.find('robot') if root.tag != 'robot' else root
    if robot is None:
        raise ConfigError(f'{src}: no <robot> element')
    pattern = robot.get('motionpattern')
    if pattern not in SUPPORTED_MOTION_PATTERNS:
        raise ConfigError(f'{src}: motion pattern {pattern!r} is not supported (only {SUPPORTED_MOTION_PATTERNS})')
    chains_xml = robot.findall('geometry/chain')
    if not chains_xml:
        raise ConfigError(f'{src}: no <geometry>/<chain> elements')
    winches = {w.get('name'): w for w in root.findall('winch')}
    cable = root.find('cable')
    min_load = _num(cable, 'minimum_load', f'{src}.cable', 0.0) if cable is not None else 0.0
    max_length = _num(cable, 'max_length', f'{src}.cable', 0.0) if cable is not None else 0.0
    app = robot.find('application')

    def tension_range(winchtype: str, where: str) -> tuple:
        w = winches.get(winchtype)
        if w is not None and w.find('cable') is not None:
            wc = w.find('cable')
            f_max = _num(wc, 'f_max', f'{where}.winch[{winchtype}].cable')
            if f_max <= 0:
                raise ConfigError(f'{src}: winch {winchtype!r} has f_max {f_max} <= 0: no tension range')
            return (min_load, f_max), _num(wc, 'l_min', f'{where}.winch[{winchtype}].cable', 0.0)
        if app is not None and app.get('max_cable_load') is not None:
            lo = _num(app, 'min_cable_load', f'{src}.application', 0.0)
            hi = _num(app, 'max_cable_load', f'{src}.application')
            return (lo, hi), 0.0
        raise ConfigError(f'{src}: {where}: winch type {winchtype!r} is not defined in the file (defined: '
                          f'{sorted(k for k in winches if k)}) and there is no <application> cable load range: '
                          f'no tension limits')

    bases, atts, joints = [], [], []
    for k, ch in enumerate(chains_xml):
        a, b, chain_joints = _chain_joints(ch, k, src, tension_range, max_length)
        joints.append(chain_joints)
        bases.append(a)
        atts.append(b)
    bases, atts = np.array(bases), np.array(atts)
    pts = np.vstack([bases, atts])
    if np.linalg.matrix_rank(pts[1:] - pts[0], tol=1e-9 * max(1.0, float(np.ptp(pts)))) < 3:
        raise ConfigError(f'{src}: motion pattern 3R3T declared, but every exit point and attachment lies in one '
                          f'plane: a planar design, which this importer does not map to a planar robot')
    mass, cog, inertia = _platform_inertia(robot.find('platform'), src)
    size = np.maximum(2 * np.max(np.abs(atts), axis=0), 1e-3)
    size = np.maximum(size, 2 * np.abs(cog))
    lo, hi = bases.min(0), bases.max(0)
    span = hi - lo
    pad = np.where(span < 1e-9, 0.01 * max(float(span.max()), 1.0), 0.0)
    name = (robot.get('name') or path.stem).strip().replace(',', ' ').replace(':', ' ') or path.stem
    out = {'name': name, 'description': f'Imported from WireX file {src} ({robot.get("author", "unknown author")}).',
           'dof': 6, 'frame': {'size': (span + 2 * pad).tolist(), 'center': (0.5 * (lo + hi)).tolist()},
           'platform': {'mass': mass, 'center_of_gravity': cog.tolist(), 'size': size.tolist()},
           'gravity': list(DEFAULT_GRAVITY),
           'chains': [{'name': f'chain{k + 1}', 'joints': j} for k, j in enumerate(joints)]}
    if inertia is not None:
        out['platform']['inertia'] = inertia
    return out


def _chain_joints(ch: ET.Element, k: int, src: str, tension_range: Callable[[str, str], tuple],
                  max_length: float) -> tuple:
    """Exit point ``a`` (3,), attachment ``b`` (3,) (m) and the three YAML joints (pivot, cable, contact)
    of the ``k``-th ``<chain>``; ``tension_range(winchtype, where)`` gives ``((t_lo, t_hi), l_min)``."""
    where = f'{src}.chain[{ch.get("id", k + 1)}]'
    base, plat = ch.find('base'), ch.find('platform')
    if base is None or plat is None:
        raise ConfigError(f'{where}: needs a <base> and a <platform> element')
    a, b = _point(base, f'{where}.base'), _point(plat, f'{where}.platform')
    rp = _rotation(plat, f'{where}.platform')
    if not np.allclose(rp, np.eye(3), atol=1e-9):
        raise ConfigError(f'{where}.platform: a non-identity attachment frame is not supported '
                          f'(point attachments only)')
    ra = _rotation(base, f'{where}.base')
    if not np.allclose(ra.T @ ra, np.eye(3), atol=1e-6):
        raise ConfigError(f'{where}.base: rotation a11..a33 is not orthonormal')
    radius = _num(base, 'radius', f'{where}.base', 0.0)
    (t_lo, t_hi), l_min = tension_range(ch.get('winchtype', ''), where)
    pivot: dict = {'name': f'pivot{k + 1}', 'type': 'R', 'status': 'passive', 'anchor': a.tolist()}
    if radius > 0:
        pivot['pulley'] = {'radius': radius, 'axis': ra[:, 2].tolist()}
    length = [max(l_min, 1e-3), max_length if max_length > 0 else 1e3]
    return a, b, [pivot,
                  {'name': f'cable{k + 1}', 'type': 'P', 'status': 'active', 'tension': [t_lo, t_hi],
                   'length': length},
                  {'name': f'contact{k + 1}', 'type': 'R', 'status': 'passive', 'attachment': b.tolist()}]


def _platform_inertia(pl: ET.Element | None, src: str) -> tuple:
    """Mass (kg), centre of gravity (3,) (m, platform frame) and inertia tensor (3 x 3 list, kg m^2, or
    ``None``) of the ``<platform>`` element: missing diagonal entries get the mean of the given ones,
    missing off-diagonal ones their symmetric partner or 0 (``None`` when no diagonal entry is given)."""
    mass = _num(pl, 'mass', f'{src}.platform') if pl is not None else 1.0
    cog_e = pl.find('centerofgravity') if pl is not None else None
    cog = _point(cog_e, f'{src}.platform.centerofgravity') if cog_e is not None else np.zeros(3)
    it = pl.find('inertiatensor') if pl is not None else None
    inertia = None
    if it is not None:
        names = [['Ixx', 'Ixy', 'Ixz'], ['Iyx', 'Iyy', 'Iyz'], ['Izx', 'Izy', 'Izz']]
        given = [[_num(it, n, f'{src}.platform.inertiatensor', None) for n in row] for row in names]
        diag = [given[i][i] for i in range(3) if given[i][i] is not None]
        fill = float(np.mean(diag)) if diag else None
        if fill is not None:
            inertia = [[(given[i][j] if given[i][j] is not None else (fill if i == j else 0.0)) for j in range(3)]
                       for i in range(3)]
            for i in range(3):
                for j in range(i):
                    if given[i][j] is None and given[j][i] is not None:
                        inertia[i][j] = given[j][i]
                    if given[j][i] is None and given[i][j] is not None:
                        inertia[j][i] = given[i][j]
    return mass, cog, inertia


def load_wcrfx(path: str | os.PathLike) -> SpatialRobot:
    """Import a WireX ``.wcrfx`` file as a validated :class:`SpatialRobot` (ConfigError with the reason)."""
    raw = wcrfx_to_dict(path)
    return spatial_robot_from_dict(raw, source=Path(path).name)


def wcrfx_to_yaml(path: str | os.PathLike) -> str:
    """The YAML text of an imported WireX design (validated first)."""
    import yaml

    robot = load_wcrfx(path)
    head = (f'# Converted from the WireX file {Path(path).name} by rcdpr convert.\n'
            f'# Fixed exit points (WireX has no rails); pulleys with the base frame z axis as swivel axis.\n')
    return head + yaml.safe_dump(spatial_robot_to_dict(robot), sort_keys=False, default_flow_style=None,
                                 width=110)
