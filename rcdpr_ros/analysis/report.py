r"""Reproduction report: each claim of the paper's section 4 (plus the Case-1 rank claim of 3.2 and
the conclusion), the number this project computes in both formulations, and whether it holds.

Everything is computed live from the core when :func:`build_report` runs; nothing is hard-coded
except the paper's statements and the poses they refer to (frame centre, sliders at home: the
paper gives no other pose). :func:`render_markdown` writes the table that ``rcdpr report`` commits
as ``docs/reproduction.md``.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

from ..core import lie
from ..core.aws import Polytope, aws_generators, available_wrench_set, capacity_margin, closure_intervals
from ..core.robot import Robot, load_robot
from ..core.workspace import compare_workspaces, sweep_workspace, workspace_grid

HOLDS, FAILS = 'holds', 'fails'
HOLDS_PAPER, HOLDS_STATICS = 'holds (paper model only)', 'holds (statics only)'
INCONSISTENT = 'inconsistent text'
#: 4.1 "truly cuboidal": six facet orientations, but the face normals are not perpendicular.
HOLDS_PARALLELEPIPED = 'holds (as a parallelepiped)'
#: Platform position of every claim (m): the frame centre.
CENTRE = (0.0, 0.0)
#: Tolerance (rad) on the paper's "extreme orientation" of 0.4 rad.
EXTREME_TOL = 0.01


@dataclass(frozen=True)
class Claim:
    """One row of the report.

    Attributes
    ----------
    key : str
        Stable identifier (used by the tests).
    section : str
        Paper section.
    statement : str
        What the paper says (quoted or closely paraphrased).
    quantity : str
        What is computed.
    paper, statics : str
        The computed result in each formulation, as printed.
    verdict : str
        ``holds``, ``fails``, ``holds (paper model only)``, ``holds (statics only)``,
        ``holds (as a parallelepiped)``, ``holds as a combination count (<n> hull vertices)`` or
        ``inconsistent text``.
    reason : str
        One line: why it does not hold (or the nuance).
    values : dict
        The raw numbers behind ``paper`` / ``statics``.
    """

    key: str
    section: str
    statement: str
    quantity: str
    paper: str
    statics: str
    verdict: str
    reason: str
    values: dict = field(default_factory=dict)


@dataclass(frozen=True)
class Report:
    """All claims plus the reconfiguration extension."""

    claims: list
    extension: list
    settings: dict

    def claim(self, key: str) -> Claim:
        """The claim with this ``key``; raises ``KeyError`` if there is none."""
        for c in self.claims:
            if c.key == key:
                return c
        raise KeyError(key)

    def as_dict(self) -> dict:
        """The report as plain dicts and lists (settings, claims, extension), for JSON."""
        return {'settings': self.settings,
                'claims': [dict(c.__dict__) for c in self.claims],
                'extension': self.extension}


# ======================================================================================================
# Helpers
# ======================================================================================================

def _aws(robot: Robot, phi: float, formulation: str) -> Polytope:
    return available_wrench_set(robot, [CENTRE[0], CENTRE[1], phi], None, formulation)


def _mirror_error(vertices: np.ndarray) -> list:
    """Largest distance from each axis-mirrored vertex to the nearest vertex, per axis (3,)."""
    out = []
    for axis in range(3):
        m = vertices.copy()
        m[:, axis] *= -1.0
        d = np.linalg.norm(m[:, None, :] - vertices[None, :, :], axis=2).min(axis=1)
        out.append(float(d.max()))
    return out


def _facet_normals(poly: Polytope, angle_deg: float = 1.0, min_area_share: float = 0.005) -> list:
    """Outward unit normals of the distinct facet orientations, each ``(3,)`` (units of the wrench space).

    Normals within ``angle_deg`` count once; facets smaller than ``min_area_share`` of the boundary
    area (slivers) are ignored. A parallelepiped has 6 (3 opposite pairs)."""
    from .figures import facet_polygons
    areas, normals = [], []
    for f in facet_polygons(poly):
        c = f.mean(axis=0)
        area = sum(0.5 * np.linalg.norm(np.cross(f[i] - c, f[(i + 1) % len(f)] - c)) for i in range(len(f)))
        n = np.cross(f[1] - f[0], f[2] - f[0])
        areas.append(area)
        normals.append(n / max(np.linalg.norm(n), 1e-300) * np.sign(np.dot(n, c - poly.centroid()) or 1.0))
    total = sum(areas)
    reps: list = []
    cos_tol = np.cos(np.radians(angle_deg))
    for a, n in zip(areas, normals):
        if a >= min_area_share * total and not any(float(n @ r) >= cos_tol for r in reps):
            reps.append(n)
    return reps


def _facet_orientations(poly: Polytope) -> int:
    """Number of distinct facet orientations (see :func:`_facet_normals`)."""
    return len(_facet_normals(poly))


def _face_normal_angles(poly: Polytope) -> list:
    """Angles (deg, in [0, 90]) between the face-normal lines of a 6-facet polytope, sorted; ``[]``
    otherwise. A cuboid has ``[90, 90, 90]``; another parallelepiped has smaller angles.

    The wrench axes mix N and N m, so the angles hold in these coordinates (N and N m at unit scale)."""
    normals = _facet_normals(poly)
    if len(normals) != 6:
        return []
    lines: list = []
    for n in normals:
        if not any(abs(float(n @ m)) >= np.cos(np.radians(1.0)) for m in lines):
            lines.append(n)
    if len(lines) != 3:
        return []
    return sorted(float(np.degrees(np.arccos(min(1.0, abs(float(a @ b))))))
                  for a, b in ((lines[0], lines[1]), (lines[0], lines[2]), (lines[1], lines[2])))


def _min_generator_angle(poly: Polytope) -> float:
    """Smallest angle (deg) between the lines of two generators."""
    w = poly.generators / np.linalg.norm(poly.generators, axis=0)
    c = np.abs(w.T @ w)
    np.fill_diagonal(c, 0.0)
    return float(np.degrees(np.arccos(np.clip(c.max(), -1.0, 1.0))))


def _mirror_text(v: dict) -> str:
    """Largest mirror error (N, N m); below 1e-9 of the polytope size it is round-off and prints as a bound."""
    err = max(v['mirror_error'])
    return '0 (round-off, < 1e-9 x size)' if err <= 1e-9 * v['size'] else f'{err:.1e}'


def _f(x: float, digits: int = 4) -> str:
    """Signed fixed-point number without a negative zero."""
    return f'{round(float(x), digits) + 0.0:+.{digits}f}'


def _fmt_iv(intervals: list) -> str:
    return ', '.join(f'[{a:+.3f}, {b:+.3f}]' for a, b in intervals) or 'none'


def _asymmetry_reason(vals: dict) -> str:
    """One line on why the Fig. 4c asymmetry claim does not hold in a formulation (from the numbers)."""
    parts = []
    for f in ('paper', 'statics'):
        v = vals[f]
        if v['max_mz_plus'] > 1e-6 and v['min_mz_minus'] >= -1e-6:
            continue
        why = []
        if v['min_mz_minus'] < -1e-6:
            why.append(f'at -0.4 it still reaches m_z = {v["min_mz_minus"]:.3g} < 0')
        if v['max_mz_plus'] <= 1e-6:
            why.append('at +0.4 it does not pass m_z = 0 (the slider adds no moment)')
        parts.append(f'{f}: ' + ' and '.join(why) + f' (margins +0.4 / -0.4: {_g(v["margin_plus"])} / '
                     f'{_g(v["margin_minus"])})')
    return '; '.join(parts)


def _checked_in_both(key: str, section: str, statement: str, quantity: str, vals: dict,
                     fmt: Callable[[dict], str], ok: bool, failure: str) -> Claim:
    """A claim checked the same way in both models: ``fmt`` prints each model's values, the verdict is
    ``holds`` when ``ok`` and else ``fails`` with ``failure`` as the reason."""
    return Claim(key=key, section=section, statement=statement, quantity=quantity, paper=fmt(vals['paper']),
                 statics=fmt(vals['statics']), verdict=HOLDS if ok else FAILS, reason='' if ok else failure,
                 values=vals)


def _images_text(v: dict) -> str:
    return f'{v["images"]} images ({v["hull_vertices"]} on the hull)'


def _verdict(ok_paper: bool, ok_statics: bool) -> str:
    """The verdict of a claim checked in both models: holds in both, in one of them only, or fails."""
    if ok_paper and ok_statics:
        return HOLDS
    return HOLDS_PAPER if ok_paper else (HOLDS_STATICS if ok_statics else FAILS)


def _combination_count_verdict(images: int, hull_vertices: int, claimed: int) -> str:
    """Verdict of a vertex-count claim that counts extreme actuator combinations."""
    if images != claimed:
        return FAILS
    if hull_vertices == claimed:
        return HOLDS
    return f'holds as a combination count ({hull_vertices} hull vertices)'


def _g(x: float) -> str:
    """A margin to 3 significant digits; round-off below 1e-12 prints as 0 (no platform-dependent noise)."""
    return '0' if abs(float(x)) < 1e-12 else f'{float(x):.3g}'


def _margin_at(robot: Robot, phi: float, formulation: str) -> float:
    mats, lo, hi, _ = aws_generators(robot, np.array([CENTRE[0], CENTRE[1], phi]), None, formulation)
    return float(capacity_margin(mats, lo, hi))


# ======================================================================================================
# Claims
# ======================================================================================================

def _case1_rank() -> Claim:
    robot = load_robot('paper_4prpr')
    generic = lie.accommodation_report(robot, [0.0, 0.0, 0.0])
    # Slider 1 left of the attachment, platform raised to the rail height minus the attachment's y:
    # cable 1 runs along the rail (theta2 = 0).
    sliders = np.array([-0.3, -0.5, -0.5, 0.5])
    pose = np.array([0.0, 0.5 - float(robot.attachments[1, 0]), 0.0])
    along = lie.accommodation_report(robot, pose, sliders)
    theta2 = float(lie.inverse_kinematics(robot, pose, sliders).theta2[0])
    j = lie.inverse_kinematics(robot, [0.0, 0.0, 0.0])
    g, xo, yo, t2 = float(j.gamma[0]), float(j.contact[0, 0]), float(j.contact[1, 0]), float(j.theta2[0])
    rank_l3_zero = int(np.linalg.matrix_rank(lie.paper_body_jacobian(0.0, t2, g, xo, yo)))
    rank_both = int(np.linalg.matrix_rank(lie.paper_body_jacobian(0.0, 0.0, g, xo, yo)))
    values = {'rank_generic': int(generic.ranks[0]), 'rank_theta2_zero': int(along.ranks[0]),
              'theta2': theta2, 'dependent_triples_theta2_zero': [list(t) for t in along.dependent_triples[0]],
              'rank_l3_zero': rank_l3_zero, 'rank_both_zero': rank_both}
    holds = values['rank_theta2_zero'] == 2 and rank_l3_zero == 2
    text = (f'rank {values["rank_generic"]} generic; {values["rank_theta2_zero"]} at theta2 = 0 '
            f'(chain 1 of paper_4prpr along its rail); {rank_l3_zero} at l3 = 0; {rank_both} when both')
    return Claim(
        key='3.2-case1-rank', section='3.2 (Case 1)',
        statement='4-PRPR passive chain: at least 3 of the 4 Jacobian columns are independent, except when '
                  'l3 = 0 or theta2 = 0, where the rank reduces to 2',
        quantity='rank of the 3x4 chain body Jacobian (adjoint construction; printed form at l3 = 0)',
        paper=text, statics='same (kinematics)', verdict=HOLDS if holds else FAILS,
        reason='' if holds else ('either condition alone only makes one 3-column subset dependent '
                                 f'({", ".join("-".join(t) for t in along.dependent_triples[0])} at theta2 = 0); '
                                 'the rank drops to 2 only when both hold'),
        values=values)


def _setup() -> Claim:
    rows = {}
    ok = True
    for name in ('paper_4rpr', 'paper_4prpr', 'paper_3rpr_1prpr'):
        r = load_robot(name)
        vals = {'frame': list(r.frame_size), 'platform': [r.platform.width, r.platform.height],
                'tension': [float(r.tension_min.min()), float(r.tension_max.max())],
                'slider_force': [float(r.slider_force_min.min()), float(r.slider_force_max.max())]}
        rows[name] = vals
        ok &= (vals['frame'] == [1.0, 1.0] and vals['platform'] == [0.39, 0.16] and vals['tension'] == [0.0, 1.0]
               and vals['slider_force'] == [-0.1, 0.1])
    v = rows['paper_4rpr']
    text = (f'frame {v["frame"][0]:g} x {v["frame"][1]:g} m, platform {v["platform"][0]:g} x {v["platform"][1]:g} m, '
            f'T in [{v["tension"][0]:g}, {v["tension"][1]:g}] N, F in [{v["slider_force"][0]:g}, '
            f'{v["slider_force"][1]:g}] N (all three robots)')
    return Claim(key='4-setup', section='4',
                 statement='1 m x 1 m frame, 0.39 m x 0.16 m platform, cables 0..1 N, mobile bases -0.1..0.1 N',
                 quantity='bundled robot descriptions paper_4rpr, paper_4prpr, paper_3rpr_1prpr',
                 paper=text, statics='same', verdict=HOLDS if ok else FAILS,
                 reason='' if ok else 'a bundled robot differs from the paper set-up', values=rows)


def _fig3_claims() -> list:
    """The claims of section 4.1 about Fig. 3 (paper_4rpr's AWS at five orientations), in the paper's order.

    Long by design: a flat list of claims, one paragraph each (values in both models, the check, the
    wording); every paragraph reads the same shared polytopes, and splitting the list would scatter it.
    """
    robot = load_robot('paper_4rpr')
    claims = []
    polys = {(f, phi): _aws(robot, phi, f) for f in ('paper', 'statics') for phi in (0.0, -0.35, 0.35, -0.4, 0.4)}

    # 16 vertices.
    vals = {f: {'images': polys[f, 0.0].n_images, 'hull_vertices': polys[f, 0.0].n_hull_vertices}
            for f in ('paper', 'statics')}
    ok = all(v['images'] == 16 for v in vals.values())
    claims.append(_checked_in_both(
        '4.1-vertex-count', '4.1', '4-RPR: the wrench polytope has 16 vertices (16 combinations of extreme tensions)',
        'extreme-combination images at phi = 0', vals, _images_text, ok, 'image count differs from 2^4'))

    # Symmetric along all three axes at phi = 0.
    vals = {}
    for f in ('paper', 'statics'):
        p = polys[f, 0.0]
        err = _mirror_error(p.vertices)
        vals[f] = {'mirror_error': err, 'size': float(np.abs(p.vertices).max())}
    ok = all(max(v['mirror_error']) <= 1e-9 * v['size'] for v in vals.values())
    claims.append(_checked_in_both(
        '4.1-symmetry', '4.1', 'the polytope at phi = 0 is symmetric along all three axes',
        'largest distance of a mirrored hull vertex (f_x, f_y, m_z mirror) to the nearest vertex', vals,
        _mirror_text, ok, 'vertex set is not mirror-symmetric'))

    # 14 external + 2 coincident internal vertices (all at max / all at min, zero wrench).
    vals = {}
    for f in ('paper', 'statics'):
        p = polys[f, 0.0]
        combos = [sorted(c) for c in p.internal_combinations]
        all_min, all_max = 0, 2 ** len(p.names) - 1
        vals[f] = {'hull_vertices': p.n_hull_vertices, 'internal': p.n_internal_vertices,
                   'internal_distinct': int(p.internal_points.shape[0]),
                   'internal_at_zero': bool(np.all(np.abs(p.internal_points) < 1e-12)),
                   'internal_are_all_min_all_max': combos == [[all_min, all_max]]}
    ok = all(v['hull_vertices'] == 14 and v['internal'] == 2 and v['internal_distinct'] == 1
             and v['internal_are_all_min_all_max'] for v in vals.values())

    def fmt(v: dict) -> str:
        return (f'{v["hull_vertices"]} hull + {v["internal"]} internal ({v["internal_distinct"]} distinct point'
                f'{", at 0" if v["internal_at_zero"] else ""}; all-min and all-max: '
                f'{"yes" if v["internal_are_all_min_all_max"] else "no"})')
    claims.append(_checked_in_both(
        '4.1-internal-vertices', '4.1',
        'at phi = 0: 14 external vertices and two coincident internal vertices, where all actuators '
        'are at their maximum or all at their minimum (zero wrench)',
        'hull / internal images at phi = 0 and their actuator combinations', vals, fmt, ok,
        'counts or combinations differ'))

    # Shift along mz.
    vals = {f: {'centroid_mz_minus': float(polys[f, -0.35].centroid()[2]),
                'centroid_mz_plus': float(polys[f, 0.35].centroid()[2])} for f in ('paper', 'statics')}
    ok = all(v['centroid_mz_minus'] > 0 > v['centroid_mz_plus'] for v in vals.values())
    claims.append(_checked_in_both(
        '4.1-mz-shift', '4.1', 'the polytope moves along +m_z at phi = -0.35 and along -m_z at phi = +0.35',
        'm_z of the polytope centre (N m) at phi = -0.35 / +0.35', vals,
        lambda v: f'{v["centroid_mz_minus"]:+.4f} / {v["centroid_mz_plus"]:+.4f}', ok,
        'centre does not shift as stated'))

    # Less moment in the same direction as |phi| grows.
    vals = {}
    for f in ('paper', 'statics'):
        vals[f] = {'min_mz': [float(polys[f, p].vertices[:, 2].min()) for p in (0.0, -0.35, -0.4)],
                   'max_mz': [float(polys[f, p].vertices[:, 2].max()) for p in (0.0, 0.35, 0.4)]}
    ok = all(np.all(np.diff(v['min_mz']) > 0) and np.all(np.diff(v['max_mz']) < 0) for v in vals.values())

    def fmt2(v: dict) -> str:
        return (f'min m_z {" > ".join(_f(x, 3) for x in v["min_mz"][::-1])} (phi = -0.4, -0.35, 0); '
                f'max m_z {" < ".join(_f(x, 3) for x in v["max_mz"][::-1])} (phi = 0.4, 0.35, 0)')
    claims.append(_checked_in_both(
        '4.1-moment-direction', '4.1',
        'the closer phi gets to -0.4 / +0.4, the less the platform can sustain a moment in that same direction',
        'extreme m_z of the AWS (N m)', vals, fmt2, ok, 'extreme moments are not monotone in phi'))

    # +-0.4 is the extreme orientation.
    vals = {f: {'closure': closure_intervals(robot, CENTRE, None, f)} for f in ('paper', 'statics')}
    ok = all(len(v['closure']) == 1 and abs(v['closure'][0][0] + 0.4) <= EXTREME_TOL
             and abs(v['closure'][0][1] - 0.4) <= EXTREME_TOL for v in vals.values())
    claims.append(_checked_in_both(
        '4.1-extreme-orientation', '4.1', 'phi = -0.4 and +0.4 rad are the extreme orientations',
        'orientation interval with wrench closure at the frame centre (rad)', vals,
        lambda v: _fmt_iv(v['closure']), ok, f'closure bounds differ from +-0.4 by > {EXTREME_TOL} rad'))

    # Disappearing / aligned hypercubes of cable 1.
    vals = {}
    for f in ('paper', 'statics'):
        frac = {}
        for p in (0.0, -0.35, 0.35):
            poly = polys[f, p]
            frac[p] = [poly.with_actuator_fixed('cable1', 'max').volume / poly.volume,
                       poly.with_actuator_fixed('cable1', 'min').volume / poly.volume]
        vals[f] = {'fraction': {str(k): v for k, v in frac.items()}}
    ok = all(v['fraction']['-0.35'][0] < 0.5 * v['fraction']['0.0'][0]
             and sum(v['fraction']['0.35']) > 0.9 for v in vals.values())

    def fmt3(v: dict) -> str:
        fr = v['fraction']
        return (f'cable-1 max / min sub-polytope volume share: {fr["0.0"][0]:.3f} each at 0, '
                f'{fr["-0.35"][0]:.3f} at -0.35, {fr["0.35"][0]:.3f} at +0.35 (together {sum(fr["0.35"]):.2f})')
    claims.append(_checked_in_both(
        '4.1-hypercubes', '4.1',
        'at the extreme poses the cable-1 hypercubes disappear (phi = -0.35) or are fully aligned (phi = +0.35)',
        'volume of the cable-1 max / min sub-polytopes over the AWS volume', vals, fmt3, ok,
        'sub-polytope volumes do not behave as described'))

    # Cuboidal at +-0.4.
    vals = {}
    for f in ('paper', 'statics'):
        vals[f] = {'facet_orientations': {str(p): _facet_orientations(polys[f, p]) for p in (0.0, -0.4, 0.4)},
                   'min_generator_angle_deg': {str(p): _min_generator_angle(polys[f, p]) for p in (0.0, -0.4, 0.4)},
                   'face_normal_angles_deg': {str(p): _face_normal_angles(polys[f, p]) for p in (-0.4, 0.4)},
                   'hull_vertices': {str(p): polys[f, p].n_hull_vertices for p in (0.0, -0.4, 0.4)}}
    six = all(v['facet_orientations']['-0.4'] == 6 and v['facet_orientations']['0.4'] == 6 for v in vals.values())
    # A cuboid: the three face-normal lines are mutually perpendicular (within 1 deg).
    cuboid = six and all(min(a) >= 89.0 for v in vals.values() for a in v['face_normal_angles_deg'].values())

    def fmt4(v: dict) -> str:
        return (f'facet orientations: {v["facet_orientations"]["0.0"]} at 0, '
                f'{v["facet_orientations"]["-0.4"]} / {v["facet_orientations"]["0.4"]} at -/+0.4; smallest angle '
                f'between cable columns {v["min_generator_angle_deg"]["-0.4"]:.2f} deg at -0.4 '
                f'({v["min_generator_angle_deg"]["0.0"]:.1f} deg at 0)')
    angles = vals['statics']['face_normal_angles_deg']['-0.4']
    claims.append(Claim(
        key='4.1-cuboidal', section='4.1', statement='the polytopes become truly cuboidal at phi = +-0.4',
        quantity='distinct facet orientations within 1 deg, slivers under 0.5 % of the boundary ignored '
                 '(a parallelepiped has 6), the angles between its face normals (a cuboid: 90 deg), and the '
                 'smallest angle between generators',
        paper=fmt4(vals['paper']), statics=fmt4(vals['statics']),
        verdict=HOLDS if cuboid else (HOLDS_PARALLELEPIPED if six else FAILS),
        reason=('two cable columns become (anti)parallel, so the zonotope degenerates to a parallelepiped, not a '
                f'cuboid: its face normals meet at {", ".join(f"{a:.1f}" for a in angles)} deg (f_x, f_y in N and '
                f'm_z in N m at unit scale; a cuboid: 90, 90, 90); qhull still lists '
                f'{vals["statics"]["hull_vertices"]["-0.4"]} vertices (sliver facets)')
        if six and not cuboid else ('' if cuboid else 'the polytope keeps more than 6 facet orientations'),
        values=vals))
    return claims


def _r_cdpr_claims() -> list:
    """The claims about the r-CDPRs (paper_4prpr, paper_3rpr_1prpr against paper_4rpr: sections 4.1, 4.2
    and the conclusion), in the paper's order.

    Long by design: a flat list of claims, one paragraph each (values in both models, the verdict, the
    reason where a model disagrees); splitting it would scatter the list.
    """
    r4 = load_robot('paper_4rpr')
    r8 = load_robot('paper_4prpr')
    r5 = load_robot('paper_3rpr_1prpr')
    claims = []

    # 2^8 = 256 vertices for the 4-PRPR.
    vals = {f: {'images': _aws(r8, 0.0, f).n_images, 'hull_vertices': _aws(r8, 0.0, f).n_hull_vertices,
                'actuators': len(r8.actuator_names)} for f in ('paper', 'statics')}
    ok_p, ok_s = vals['paper']['images'] == 256, vals['statics']['images'] == 256
    claims.append(Claim(
        key='4.1-256-vertices', section='4.1', statement='a 4-cable r-CDPR with 8 actuators has 2^8 = 256 vertices',
        quantity='extreme-combination images of paper_4prpr at the centre, phi = 0',
        paper=_images_text(vals['paper']), statics=_images_text(vals['statics']),
        verdict=_combination_count_verdict(vals['paper']['images'], vals['paper']['hull_vertices'], 256),
        reason=(f'2^8 = 256 counts the extreme combinations of the 8 actuators: the paper model maps them to 256 '
                f'images, of which only {vals["paper"]["hull_vertices"]} are vertices of the polytope (the rest lie '
                'inside it)' + ('' if ok_s else '; statics: slider forces add no platform wrench, so only the 4 '
                                'cable columns generate the AWS (2^4 images)')), values=vals))

    # 16 (2^5) for the 3-RPR + 1-PRPR.
    vals = {f: {'images': _aws(r5, 0.0, f).n_images, 'hull_vertices': _aws(r5, 0.0, f).n_hull_vertices,
                'actuators': len(r5.actuator_names)} for f in ('paper', 'statics')}
    claims.append(Claim(
        key='4.2-16-vertices', section='4.2', statement='the number of vertices for this structure is 16 (2^5)',
        quantity='extreme-combination images of paper_3rpr_1prpr at the centre, phi = 0',
        paper=f'{vals["paper"]["images"]} images ({vals["paper"]["hull_vertices"]} on the hull), '
              f'{vals["paper"]["actuators"]} actuators',
        statics=f'{vals["statics"]["images"]} images ({vals["statics"]["hull_vertices"]} on the hull), '
                f'4 cable generators', verdict=INCONSISTENT,
        reason=f'2^5 = 32, not 16: the paper model has {vals["paper"]["images"]} images; 16 = 2^4 is the statics '
               'count (the slider force is no generator)', values=vals))

    # No pose with phi < -0.4.
    vals = {f: {'closure': closure_intervals(r5, CENTRE, None, f)} for f in ('paper', 'statics')}

    def lower_ok(v: dict) -> bool:
        return len(v['closure']) >= 1 and abs(v['closure'][0][0] + 0.4) <= EXTREME_TOL
    ok_p, ok_s = lower_ok(vals['paper']), lower_ok(vals['statics'])
    claims.append(Claim(
        key='4.2-lower-limit', section='4.2 (Fig. 4b)',
        statement='as phi approaches -0.4 the cables reach their limits and no pose with phi < -0.4 can be generated',
        quantity='orientation interval with wrench closure at the centre (rad), searched over [-pi/2, pi/2]',
        paper=_fmt_iv(vals['paper']['closure']), statics=_fmt_iv(vals['statics']['closure']),
        verdict=_verdict(ok_p, ok_s),
        reason=('paper model: the slider column keeps wrench closure over the whole searched range'
                if ok_s and not ok_p else ''), values=vals))

    # Lowest vertex just above mz = 0 at -0.4.
    vals = {f: {'min_mz': float(_aws(r5, -0.4, f).vertices[:, 2].min())} for f in ('paper', 'statics')}
    tol = 1e-9
    ok_p, ok_s = vals['paper']['min_mz'] >= -tol, vals['statics']['min_mz'] >= -tol
    claims.append(Claim(
        key='4.2-lowest-vertex', section='4.2 (Fig. 4b)',
        statement='at phi = -0.4 the lowest vertex lies just above m_z = 0: no further negative moment',
        quantity='smallest m_z of the AWS at phi = -0.4 (N m)',
        paper=_f(vals['paper']['min_mz']), statics=_f(vals['statics']['min_mz']),
        verdict=_verdict(ok_p, ok_s),
        reason=('paper model: the slider column reaches negative moments; statics: the lowest vertex is the '
                'zero-tension image, on the plane (with T_min = 0 it cannot lie above it)')
        if ok_s and not ok_p else '', values=vals))

    # Asymmetry at +0.4 thanks to the slider.
    vals = {}
    for f in ('paper', 'statics'):
        vals[f] = {'min_mz_minus': float(_aws(r5, -0.4, f).vertices[:, 2].min()),
                   'max_mz_plus': float(_aws(r5, 0.4, f).vertices[:, 2].max()),
                   'margin_minus': _margin_at(r5, -0.4, f), 'margin_plus': _margin_at(r5, 0.4, f)}

    def asym(v: dict) -> bool:  # +0.4 extends past mz = 0 while -0.4 does not
        return v['max_mz_plus'] > 1e-6 and v['min_mz_minus'] >= -1e-6

    ok_p, ok_s = asym(vals['paper']), asym(vals['statics'])

    def fmt5(v: dict) -> str:
        return (f'max m_z at +0.4: {_f(v["max_mz_plus"])}; min m_z at -0.4: {_f(v["min_mz_minus"])}; '
                f'margin +0.4 / -0.4: {_f(v["margin_plus"])} / {_f(v["margin_minus"])}')
    claims.append(Claim(
        key='4.2-asymmetry', section='4.2 (Fig. 4c)',
        statement='unlike phi = -0.4, phi = +0.4 stays realizable thanks to the mobile slider: further positive '
                  'moments can be sustained', quantity='AWS extent past m_z = 0 (N m) and capacity margin at -/+0.4',
        paper=fmt5(vals['paper']), statics=fmt5(vals['statics']),
        verdict=_verdict(ok_p, ok_s),
        reason=_asymmetry_reason(vals) if not (ok_p and ok_s) else '', values=vals))

    # Single mobile base greatly increases the AWS.
    vals = {}
    for f in ('paper', 'statics'):
        v5, v4 = _aws(r5, 0.0, f).volume, _aws(r4, 0.0, f).volume
        vals[f] = {'volume_1prpr': v5, 'volume_4rpr': v4, 'ratio': v5 / v4}
    _, lo, hi, _ = aws_generators(r5, np.array([CENTRE[0], CENTRE[1], 0.0]), None, 'statics')
    vals['statics']['cable1_effective_max_N'] = float(hi[0])
    ok_p, ok_s = vals['paper']['ratio'] > 1.2, vals['statics']['ratio'] > 1.2
    claims.append(Claim(
        key='4.2-single-base-gain', section='4.2',
        statement='the AWS at the end-effector is greatly increased simply with the addition of a single mobile base',
        quantity='AWS volume of paper_3rpr_1prpr / paper_4rpr at the centre, phi = 0',
        paper=(f'{vals["paper"]["ratio"]:.2f} x ({vals["paper"]["volume_1prpr"]:.3f} / '
               f'{vals["paper"]["volume_4rpr"]:.3f})'),
        statics=f'{vals["statics"]["ratio"]:.2f} x ({vals["statics"]["volume_1prpr"]:.3f} / '
                f'{vals["statics"]["volume_4rpr"]:.3f})',
        verdict=_verdict(ok_p, ok_s),
        reason=(f'statics: the slider adds no platform wrench and its +-0.1 N limit caps cable 1 at '
                f'{vals["statics"]["cable1_effective_max_N"]:.3f} N, so the AWS shrinks') if ok_p and not ok_s else '',
        values=vals))

    # Conclusion: redundancy increases the wrench set.
    vals = {}
    for f in ('paper', 'statics'):
        v8, v4 = _aws(r8, 0.0, f).volume, _aws(r4, 0.0, f).volume
        vals[f] = {'volume_4prpr': v8, 'volume_4rpr': v4, 'ratio': v8 / v4}
    ok_p, ok_s = vals['paper']['ratio'] > 1.2, vals['statics']['ratio'] > 1.2
    claims.append(Claim(
        key='5-redundancy-gain', section='5',
        statement='with actuation and/or kinematic redundancy the set of wrenches that can be applied and sustained '
                  'at those poses is significantly increased',
        quantity='AWS volume of paper_4prpr / paper_4rpr at the centre, phi = 0, sliders at home',
        paper=f'{vals["paper"]["ratio"]:.2f} x', statics=f'{vals["statics"]["ratio"]:.3f} x',
        verdict=_verdict(ok_p, ok_s),
        reason=('statics, at the same pose and slider positions: active sliders only cap their cables; the '
                'redundancy pays off by moving the sliders (see the reconfiguration section)')
        if ok_p and not ok_s else '', values=vals))
    return claims


def _extension(grid: Sequence[int], orientations: Sequence[float], budget: int, required: dict) -> list:
    """Workspace with sliders at home vs placed by the planner (statics)."""
    rows = []
    for name, req in required.items():
        robot = load_robot(name)
        g = workspace_grid(robot, int(grid[0]), int(grid[1]), orientations)
        fixed = sweep_workspace(robot, g, 'statics', req, 'fixed')
        optimal = sweep_workspace(robot, g, 'statics', req, 'optimal', budget=budget)
        cmp = compare_workspaces(fixed, optimal)
        rows.append({'robot': name, 'required': [list(map(float, req[0])), list(map(float, req[1]))],
                     'grid': [int(grid[0]), int(grid[1])], 'orientations': [float(p) for p in orientations],
                     'budget': budget, 'comparison': cmp,
                     'fixed_fraction': fixed.summary()['feasible_fraction'],
                     'optimal_fraction': optimal.summary()['feasible_fraction']})
    return rows


#: Required wrench boxes of the reconfiguration extension (N, N, N m): a tenth of the tension range.
EXTENSION_REQUIRED = {
    'paper_4rpr': ((-0.1, -0.1, -0.01), (0.1, 0.1, 0.01)),
    'paper_4prpr': ((-0.05, -0.05, -0.005), (0.05, 0.05, 0.005)),
}


def build_report(workspace_grid_size: Sequence[int] = (21, 21),
                 workspace_orientations: Sequence[float] = (-0.4, -0.2, 0.0, 0.2, 0.4),
                 workspace_budget: int = 1000, include_extension: bool = True) -> Report:
    """Compute every claim (and the reconfiguration extension) from the core.

    Parameters
    ----------
    workspace_grid_size : (nx, ny)
        Grid of the extension's workspace sweeps.
    workspace_orientations : sequence of float
        Orientations of those sweeps (rad).
    workspace_budget : int
        Planner budget per pose of the optimal-slider sweeps.
    include_extension : bool
        Run the workspace sweeps (the slow part, a few seconds).
    """
    claims = [_case1_rank(), _setup()] + _fig3_claims() + _r_cdpr_claims()
    ext = _extension(workspace_grid_size, workspace_orientations, workspace_budget, EXTENSION_REQUIRED) \
        if include_extension else []
    settings = {'position': list(CENTRE), 'sliders': 'home (frame corners)',
                'workspace_grid': list(workspace_grid_size), 'workspace_orientations': list(workspace_orientations),
                'workspace_budget': workspace_budget}
    return Report(claims=claims, extension=ext, settings=settings)


#: The modelling choices behind the paper-model column (see :mod:`rcdpr_ros.core.wrench`).
MODEL_NOTE = ('The paper-model column is this project\'s reading of the printed model, not the paper\'s own '
              'numbers: Case 4 (some sliders active, others locked) is assembled chain by chain (a locked chain '
              'keeps the Case-2 cable column, an active chain adds its slider column w_l1 and the Case-3 cable '
              'column w_l3), and every cable column is oriented so that the cable pulls (a non-negative force '
              'component along the cable, the paper\'s "positive tensions"); see `rcdpr_ros/core/wrench.py`. '
              'A **fails** or **holds (statics only)** verdict on a wrench-set claim therefore says the claim does not '
              'follow from '
              'these columns, not that the paper reports a different result.')


def _cell(text: str) -> str:
    return text.replace('|', '\\|').replace('\n', ' ')


def render_markdown(report: Report, figures: Sequence[str] = ('figures/fig3_paper_4rpr.png',
                                                              'figures/fig4_paper_3rpr_1prpr.png')) -> str:
    """The report as markdown (the content of ``docs/reproduction.md``)."""
    lines = ['# Reproduction of Raman, Schmid & Krovi, section 4', '',
             'Generated by `rcdpr report --out docs/reproduction.md`; every number below is computed by the '
             'core when the command runs. Two formulations are compared: **paper** (the selectively '
             'non-reciprocal wrenches as printed) and **statics** (two-force-member cables, slider '
             'equilibrium; the project default). Unless a row says otherwise, the platform is at the frame '
             'centre with the sliders at home (the frame corners), wrenches in the platform frame '
             '(N, N, N m).', '', MODEL_NOTE, '']
    counts: dict = {}
    for c in report.claims:
        counts[c.verdict] = counts.get(c.verdict, 0) + 1
    lines.append('Summary: ' + ', '.join(f'{n} {v}' for v, n in sorted(counts.items())) + '.')
    lines += ['', '| section | claim | computed | paper model | statics | verdict | why |',
              '| --- | --- | --- | --- | --- | --- | --- |']
    for c in report.claims:
        lines.append('| ' + ' | '.join(_cell(x) for x in (c.section, c.statement, c.quantity, c.paper, c.statics,
                                                          f'**{c.verdict}**', c.reason)) + ' |')
    if figures:
        lines += ['', '## Figures', '',
                  'Regenerated with `rcdpr figure paper --out docs/figures` (top row: paper model, bottom row: '
                  'statics; red: cable 1 at its maximum tension, green: at its minimum; volumes in N^3 m; the rows '
                  'share axis limits unless the figure title says they are per row).', '']
        lines += [f'![{f}]({f})' for f in figures]
    if report.extension:
        lines += ['', '## Beyond the paper: what reconfiguration buys (statics)', '',
                  'In the statics model a slider adds no platform wrench; its value is where it puts the exit '
                  'point. The wrench-feasible workspace with the sliders at home is compared with the sliders '
                  'placed per pose by the planner (`rcdpr workspace ROBOT --sliders optimal`), for a required '
                  'wrench box around zero. Areas count positions feasible in at least one orientation.', '',
                  '| robot | required box (N, N, N m) | grid | feasible area fixed (m^2) | optimal (m^2) | '
                  'feasible poses fixed / optimal | mean margin fixed / optimal | smallest per-pose gain |',
                  '| --- | --- | --- | --- | --- | --- | --- | --- |']
        for row in report.extension:
            c = row['comparison']
            lo, hi = row['required']
            mm = c['mean_margin']
            lines.append(
                f'| {row["robot"]} | [{", ".join(f"{v:g}" for v in lo)}] .. [{", ".join(f"{v:g}" for v in hi)}] | '
                f'{row["grid"][0]} x {row["grid"][1]} x {len(row["orientations"])} phi '
                f'({", ".join(f"{p:g}" for p in row["orientations"])}) | {c["union_area_m2"]["fixed"]:.3f} | '
                f'{c["union_area_m2"]["optimal"]:.3f} | '
                f'{c["feasible_poses"]["fixed"]} / {c["feasible_poses"]["optimal"]} | '
                f'{mm["fixed"]:.4f} / {mm["optimal"]:.4f} | {c["min_pose_gain"]:.2e} |')
    lines.append('')
    return '\n'.join(lines)
