r"""Figures: the paper's AWS polytopes (Figures 3 and 4), closure vs slider position, workspace maps.

Every figure is built in two steps: a ``*_data`` function computes what is drawn from the core
(pure numpy, testable), and a ``render_*`` function draws it with matplotlib (Agg canvas, imported
lazily) and writes the image files plus a data file with exactly the arrays that were plotted.

Paper figures
-------------
Figure 3 of Raman, Schmid & Krovi shows the AWS of the 4-RPR robot (``paper_4rpr``) at
``phi = 0, -0.35, +0.35`` rad, Figure 4 the 3-RPR + 1-PRPR robot (``paper_3rpr_1prpr``) at
``phi = 0, -0.4, +0.4`` rad, both at the frame centre with the sliders at home. Each panel draws the
AWS in ``(f_x [N], f_y [N], m_z [N m])`` (platform frame) as a translucent hull, the sub-polytope
with cable 1 at its maximum tension (red) and at its minimum (green)
(:meth:`~rcdpr_ros.core.aws.Polytope.with_actuator_fixed`), the hull vertices (dots) and the
images of extreme actuator combinations that are not hull vertices (rings, the paper's "internal
vertices"); a legend under the panels says so. One row per formulation (``paper``, ``statics``); the
panels of a row share axis limits, and so do the rows unless one of them would be squashed (it spans
less than :data:`ROW_LIMIT_SHARE` of the figure's range along some axis, as the statics row of Figure
4 does): that row then gets its own limits, and the figure title says so.

Another actuator can colour the sub-polytopes (``actuator='slider1'`` for Figure 4, whose text says
red/green are the slider force at its maximum/minimum). A formulation in which that actuator is no
generator of the AWS (``statics`` for a slider: its force balances the cable along the rail, so it
only bounds that cable's tension) draws its row without sub-polytopes, and the panel titles say so
and give the cable's bounds. Files of a non-default actuator get its name in the stem
(:func:`paper_figure_stem`), so the default figures are not overwritten.
"""
from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ..core.aws import Polytope, available_wrench_set, closure_intervals
from ..core.errors import InputError
from ..core.robot import Robot, load_robot
from ..core.workspace import WorkspaceMap

#: The paper's figures: stem -> (robot, orientations in rad).
PAPER_FIGURES = {
    'fig3_paper_4rpr': ('paper_4rpr', (0.0, -0.35, 0.35)),
    'fig4_paper_3rpr_1prpr': ('paper_3rpr_1prpr', (0.0, -0.4, 0.4)),
}
#: Figure number -> stem of :data:`PAPER_FIGURES`.
PAPER_FIGURE_NUMBERS = {3: 'fig3_paper_4rpr', 4: 'fig4_paper_3rpr_1prpr'}
#: Actuator of the red/green sub-polytopes by default (the stems of its files carry no actuator name).
DEFAULT_ACTUATOR = 'cable1'
FORMULATIONS = ('paper', 'statics')
IMAGE_FORMATS = ('png', 'svg')
AXIS_LABELS = ('$f_x$ [N]', '$f_y$ [N]', '$m_z$ [N m]')
_COLORS = {'aws': '#4c72b0', 'max': '#d62728', 'min': '#2ca02c'}
_EXCLUDED = '#bbbbbb'  # heatmap cells of excluded poses
#: Orientation panels drawn per row of a workspace heatmap (evenly spaced) by default.
MAX_SLICES = 6
#: Default PNG resolution of the paper figures (dpi).
PAPER_DPI = 150
#: With ``row_limits='auto'`` a row of a paper figure gets its own axis limits when it spans less than
#: this share of the whole figure's range along some axis.
ROW_LIMIT_SHARE = 0.5
ROW_LIMIT_MODES = ('auto', 'shared', 'per_row')
#: Wrench-space volume unit (f_x [N] x f_y [N] x m_z [N m]).
VOLUME_UNIT = 'N$^3$ m'


def _figure(width: float, height: float) -> Any:
    """A matplotlib Figure on the Agg canvas (no pyplot, no display)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    fig = Figure(figsize=(width, height))
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Any, out_dir: Path, stem: str, formats: Sequence[str], dpi: int) -> list:
    import matplotlib
    paths = []
    for fmt in formats:
        if fmt not in IMAGE_FORMATS:
            raise InputError(f'formats: {fmt!r} is not one of {IMAGE_FORMATS}')
        path = out_dir / f'{stem}.{fmt}'
        meta = {'Software': None} if fmt == 'png' else {'Date': None}  # reproducible files
        # SVG: text as text (smaller, searchable) and fixed element ids (reproducible diffs).
        with matplotlib.rc_context({'svg.fonttype': 'none', 'svg.hashsalt': 'rcdpr_ros'}):
            fig.savefig(path, dpi=dpi, format=fmt, metadata=meta)
        paths.append(path)
    return paths


# ======================================================================================================
# Polytope geometry for drawing
# ======================================================================================================

@dataclass(frozen=True)
class PolytopeView:
    """What is drawn of one polytope.

    Attributes
    ----------
    label : str
        ``'aws'``, ``'<actuator>_max'`` or ``'<actuator>_min'``.
    vertices : ndarray (V, 3)
        Hull vertices (``(f_x, f_y, m_z)``, N, N, N m) — for a degenerate set, its distinct images.
    facets : list of ndarray (n_i, 3)
        Facet polygons, vertices in boundary order (a flat set is one polygon).
    internal_points : ndarray (I, 3)
        Images of extreme combinations that are not hull vertices.
    volume : float
    """

    label: str
    vertices: np.ndarray
    facets: list
    internal_points: np.ndarray
    volume: float


def _order_polygon(points: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """Points of a convex planar polygon in boundary order around ``normal``."""
    c = points.mean(axis=0)
    e1 = points[np.argmax(np.linalg.norm(points - c, axis=1))] - c
    e1 /= max(np.linalg.norm(e1), 1e-300)
    e2 = np.cross(normal, e1)
    ang = np.arctan2((points - c) @ e2, (points - c) @ e1)
    return points[np.argsort(ang)]


def facet_polygons(poly: Polytope) -> list:
    """Facet polygons of a polytope, each ``(n_i, 3)`` in boundary order.

    Full-dimensional: one polygon per H-representation row (vertices on the plane ``a . v = b``).
    Flat (rank 2): the planar hull of the images as one polygon. Lower rank or empty: no polygon.
    """
    if poly.empty:
        return []
    if not poly.degenerate:
        scale = max(float(np.abs(poly.vertices).max()), 1e-12)
        out = []
        for a, b in zip(poly.A, poly.b):
            on = np.abs(poly.vertices @ a - b) <= 1e-7 * scale
            if on.sum() >= 3:
                out.append(_order_polygon(poly.vertices[on], a))
        return out
    pts = np.unique(np.round(poly.images, 12), axis=0)
    centred = pts - pts.mean(axis=0)
    if len(pts) < 3:
        return []
    _, sv, vt = np.linalg.svd(centred, full_matrices=False)
    if sv.size < 2 or sv[1] <= 1e-9 * max(sv[0], 1e-300):
        return []
    from scipy.spatial import ConvexHull
    hull = ConvexHull(centred @ vt[:2].T)
    return [pts[hull.vertices]]


def polytope_view(poly: Polytope, label: str) -> PolytopeView:
    """The drawable view of ``poly``."""
    vertices = poly.vertices if len(poly.vertices) else np.zeros((0, 3))
    return PolytopeView(label=label, vertices=np.array(vertices, dtype=float), facets=facet_polygons(poly),
                        internal_points=np.array(poly.internal_points, dtype=float).reshape(-1, 3),
                        volume=float(poly.volume))


# ======================================================================================================
# Paper figures (3 and 4)
# ======================================================================================================

@dataclass(frozen=True)
class PaperPanel:
    """One panel: the AWS of one formulation at one orientation, with the fixed-actuator sub-polytopes.

    ``at_max`` / ``at_min`` are ``None`` when the figure's actuator is no generator of this AWS
    (a slider in the ``statics`` formulation); ``note`` then says why (empty otherwise).
    """

    formulation: str
    pose: np.ndarray
    aws: PolytopeView
    at_max: PolytopeView | None
    at_min: PolytopeView | None
    polytope: Polytope
    note: str = ''


@dataclass(frozen=True)
class PaperFigureData:
    """Data of a paper figure: ``panels[row][col]`` for formulation ``row`` and orientation ``col``."""

    robot: str
    actuator: str
    position: np.ndarray
    sliders: np.ndarray
    orientations: tuple
    formulations: tuple
    panels: list
    limits: np.ndarray  # (3, 2) axis limits covering every panel (N, N, N m)
    row_limits: np.ndarray | None = None  # (rows, 3, 2) axis limits of each row; None: ``limits`` everywhere

    def limits_of_row(self, row: int) -> np.ndarray:
        """Axis limits ``(3, 2)`` of the panels of ``row`` (N, N, N m)."""
        return self.limits if self.row_limits is None else self.row_limits[row]

    @property
    def rows_share_limits(self) -> bool:
        """Every row uses the figure's limits."""
        return self.row_limits is None or all(np.array_equal(r, self.limits) for r in self.row_limits)

    @property
    def notes(self) -> list:
        """``notes[row][col]``: why a panel has no sub-polytopes ('' where it has them)."""
        return [[p.note for p in row] for row in self.panels]


def _not_a_generator_note(robot: Robot, formulation: str, actuator: str, poly: Polytope) -> str:
    """Why ``actuator`` colours no sub-polytope of ``poly`` (and, for a slider, what it does instead).

    In the ``statics`` formulation an active slider's force balances its cable along the rail
    (:func:`~rcdpr_ros.core.wrench.effective_tension_bounds`): it only narrows that cable's tension
    interval, which is reported (N).
    """
    if actuator in robot.slider_names and poly.lower.shape == (len(robot.cable_names),):
        i = robot.slider_chains[robot.slider_names.index(actuator)]
        cable, lo, hi = robot.cable_names[i], float(poly.lower[i]), float(poly.upper[i])
        if lo == float(robot.tension_min[i]) and hi == float(robot.tension_max[i]):
            effect = f'it leaves {cable} at [{lo:.3f}, {hi:.3f}] N'
        elif lo == float(robot.tension_min[i]):
            effect = f'it caps {cable} at {hi:.3f} N'
        else:
            effect = f'it bounds {cable} to [{lo:.3f}, {hi:.3f}] N'
        return f'{formulation}: {actuator} is not a generator; {effect}'
    return f'{formulation}: {actuator} is not a generator of this AWS'


def _padded_limits(points: np.ndarray) -> np.ndarray:
    """Axis limits ``(3, 2)`` around ``points (N, 3)`` with a 6 % margin."""
    lo, hi = points.min(axis=0), points.max(axis=0)
    pad = 0.06 * np.maximum(hi - lo, 1e-9)
    return np.column_stack([lo - pad, hi + pad])


def paper_figure_data(robot: Robot | str, orientations: Sequence[float], formulations: Sequence[str] = FORMULATIONS,
                      position: Sequence[float] = (0.0, 0.0), sliders: Any = None,
                      actuator: str = 'cable1', row_limits: str = 'auto') -> PaperFigureData:
    """AWS polytopes of the paper figure panels (platform frame), computed with the core.

    Parameters
    ----------
    robot : Robot or name
    orientations : sequence of float
        Platform orientations of the columns (rad).
    formulations : sequence of {'paper', 'statics'}
        One row each.
    position : (2,)
        Platform centre (m); the paper's figures are at the frame centre.
    sliders : (k,), optional
        Slider coordinates (m); home by default.
    actuator : str
        Actuator held at its maximum (red) and minimum (green) in the sub-polytopes: one of the
        robot's actuators (``robot.actuator_names``). A row of a formulation in which it is no
        generator (a slider in ``statics``) gets no sub-polytopes and a :attr:`PaperPanel.note`.
    row_limits : {'auto', 'shared', 'per_row'}
        Axis limits: one set for the whole figure (``shared``), one per row (``per_row``), or shared
        except for rows that span less than :data:`ROW_LIMIT_SHARE` of the figure's range along some
        axis (``auto``).
    """
    if row_limits not in ROW_LIMIT_MODES:
        raise InputError(f'row_limits: {row_limits!r} is not one of {ROW_LIMIT_MODES}')
    robot = load_robot(robot) if isinstance(robot, str) else robot
    s = robot.home_sliders() if sliders is None else np.asarray(sliders, dtype=float)
    if actuator not in robot.actuator_names:
        raise InputError(f'actuator: {actuator!r} is not one of {list(robot.actuator_names)}')
    panels = []
    for form in formulations:
        row = []
        for phi in orientations:
            pose = np.array([position[0], position[1], float(phi)])
            poly = available_wrench_set(robot, pose, s, form)
            if actuator in poly.names:
                at_max = polytope_view(poly.with_actuator_fixed(actuator, 'max'), f'{actuator}_max')
                at_min = polytope_view(poly.with_actuator_fixed(actuator, 'min'), f'{actuator}_min')
                note = ''
            else:
                at_max = at_min = None
                note = _not_a_generator_note(robot, form, actuator, poly)
            row.append(PaperPanel(formulation=form, pose=pose, aws=polytope_view(poly, 'aws'), at_max=at_max,
                                  at_min=at_min, polytope=poly, note=note))
        panels.append(row)
    shared = _padded_limits(np.vstack([p.polytope.images for row in panels for p in row]))
    span = shared[:, 1] - shared[:, 0]
    per_row = []
    for row in panels:
        own = _padded_limits(np.vstack([p.polytope.images for p in row]))
        squashed = bool(np.any(own[:, 1] - own[:, 0] < ROW_LIMIT_SHARE * span))
        per_row.append(own if row_limits == 'per_row' or (row_limits == 'auto' and squashed) else shared)
    return PaperFigureData(robot=robot.name, actuator=actuator, position=np.asarray(position, float), sliders=s,
                           orientations=tuple(float(p) for p in orientations), formulations=tuple(formulations),
                           panels=panels, limits=shared, row_limits=np.array(per_row).reshape(len(panels), 3, 2))


def _draw_view(ax: Any, view: PolytopeView | None, color: str, alpha: float, edge: str, lw: float) -> None:
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection
    if view is not None and view.facets:
        ax.add_collection3d(Poly3DCollection([f.tolist() for f in view.facets], facecolors=color, alpha=alpha,
                                             edgecolors=edge, linewidths=lw))


def _fixed_value_suffixes(data: PaperFigureData) -> tuple:
    """Legend suffixes ``(at max, at min)`` when some row has no sub-polytopes, else ``('', '')``.

    They give the actuator's bounds (N) and the rows it colours, e.g. ``' (+0.1 N, paper row)'``.
    """
    rows = [r for r, row in enumerate(data.panels) if any(p.at_max is not None for p in row)]
    if len(rows) == len(data.panels):
        return '', ''
    if not rows:
        return ' (not a generator in any row)', ' (not a generator in any row)'
    polys = [p.polytope for r in rows for p in data.panels[r] if p.at_max is not None]
    k = [p.names.index(data.actuator) for p in polys]
    his = {float(p.upper[j]) for p, j in zip(polys, k)}
    los = {float(p.lower[j]) for p, j in zip(polys, k)}
    where = '/'.join(data.formulations[r] for r in rows) + (' row' if len(rows) == 1 else ' rows')
    hi = f'{his.pop():+g} N, ' if len(his) == 1 else ''
    lo = f'{los.pop():+g} N, ' if len(los) == 1 else ''
    return f' ({hi}{where})', f' ({lo}{where})'


def _paper_legend(fig: Any, actuator: str, suffixes: tuple = ('', '')) -> None:
    """Figure legend of the paper figures (proxy artists: 3-D collections have no legend handles)."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch
    handles = [Patch(facecolor=_COLORS['aws'], alpha=0.35, edgecolor='#2b3f66', label='AWS (available wrench set)'),
               Patch(facecolor=_COLORS['max'], alpha=0.6, edgecolor='#7f1010',
                     label=f'{actuator} at its maximum{suffixes[0]}'),
               Patch(facecolor=_COLORS['min'], alpha=0.6, edgecolor='#145214',
                     label=f'{actuator} at its minimum{suffixes[1]}'),
               Line2D([], [], ls='', marker='o', ms=4, color='k', label='hull vertices'),
               Line2D([], [], ls='', marker='o', ms=7, mfc='none', mec='k',
                      label='internal images (extreme combinations inside the hull)')]
    # Longer labels (with the fixed values) take two lines: one would be wider than the figure.
    ncol = len(handles) if suffixes == ('', '') else 3
    fig.legend(handles=handles, loc='lower center', ncol=ncol, fontsize=9, frameon=False,
               bbox_to_anchor=(0.5, 0.0))


def render_paper_figure(data: PaperFigureData, out_dir: str | Path, stem: str,
                        formats: Sequence[str] = IMAGE_FORMATS, dpi: int = PAPER_DPI) -> list:
    """Draw a paper figure; writes ``<stem>.<fmt>`` and ``<stem>_data.npz``; returns the paths.

    The NPZ holds, per panel ``r<row>c<col>``, the arrays that were drawn: ``..._aws_vertices``,
    ``..._max_vertices``, ``..._min_vertices`` (``(0, 3)`` in a row without sub-polytopes),
    ``..._internal_points``, plus ``orientations``, ``formulations``, ``limits`` (3, 2: covering every
    panel) and ``row_limits`` (rows, 3, 2: the limits each row is drawn with). When some row has no
    sub-polytopes, ``actuator`` and ``notes`` (rows, cols: the panel notes, '' elsewhere) too.
    """
    import mpl_toolkits.mplot3d  # noqa: F401  (registers the 3-D projection)
    from matplotlib.ticker import MaxNLocator
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    n_rows, n_cols = len(data.panels), len(data.orientations)
    fig = _figure(4.4 * n_cols, 4.2 * n_rows + 1.0)
    row_limits = np.array([data.limits_of_row(r) for r in range(n_rows)]).reshape(n_rows, 3, 2)
    arrays = {'orientations': np.array(data.orientations), 'formulations': np.array(data.formulations),
              'limits': data.limits, 'row_limits': row_limits, 'position': data.position, 'sliders': data.sliders}
    for r, row in enumerate(data.panels):
        for c, panel in enumerate(row):
            ax = fig.add_subplot(n_rows, n_cols, r * n_cols + c + 1, projection='3d')
            _draw_view(ax, panel.aws, _COLORS['aws'], 0.13, '#2b3f66', 0.6)
            _draw_view(ax, panel.at_max, _COLORS['max'], 0.38, '#7f1010', 0.4)
            _draw_view(ax, panel.at_min, _COLORS['min'], 0.38, '#145214', 0.4)
            v = panel.aws.vertices
            if len(v):
                ax.scatter(v[:, 0], v[:, 1], v[:, 2], s=7, c='k', depthshade=False)
            ip = panel.aws.internal_points
            if len(ip):
                ax.scatter(ip[:, 0], ip[:, 1], ip[:, 2], s=30, facecolors='none', edgecolors='k',
                           linewidths=0.8, depthshade=False)
            for k, setter in enumerate((ax.set_xlim, ax.set_ylim, ax.set_zlim)):
                setter(*row_limits[r, k])
            ax.set_xlabel(AXIS_LABELS[0], fontsize=9, labelpad=4)
            ax.set_ylabel(AXIS_LABELS[1], fontsize=9, labelpad=4)
            ax.set_zlabel(AXIS_LABELS[2], fontsize=9, labelpad=4)
            ax.tick_params(labelsize=8, pad=1)
            for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
                axis.set_major_locator(MaxNLocator(nbins=5))  # 8-pt labels on the receding axis must not touch
            ax.view_init(elev=18, azim=-58)
            poly = panel.polytope
            note = f'\n{panel.note}' if panel.note else ''
            ax.set_title(f'{panel.formulation}, $\\phi$ = {panel.pose[2]:+.2f} rad\n'
                         f'{poly.n_images} images, {poly.n_hull_vertices} hull vertices, '
                         f'V = {poly.volume:.3g} {VOLUME_UNIT}{note}', fontsize=9)
            key = f'r{r}c{c}'
            arrays[f'{key}_aws_vertices'] = panel.aws.vertices
            for at, view in (('max', panel.at_max), ('min', panel.at_min)):
                arrays[f'{key}_{at}_vertices'] = np.zeros((0, 3)) if view is None else view.vertices
            arrays[f'{key}_internal_points'] = panel.aws.internal_points
    limits_note = ('axis limits shared by all panels' if data.rows_share_limits
                   else 'axis limits per row (compare the rows by their tick labels)')
    fig.suptitle(f'AWS of {data.robot} at ({data.position[0]:g}, {data.position[1]:g}) m, sliders at '
                 f'{np.round(data.sliders, 3).tolist()} m; {limits_note}', fontsize=10)
    if any(p.note for row in data.panels for p in row):
        arrays['actuator'] = np.array(data.actuator)
        arrays['notes'] = np.array(data.notes)
    suffixes = _fixed_value_suffixes(data)
    _paper_legend(fig, data.actuator, suffixes)
    fig.subplots_adjust(left=0.02, right=0.96, bottom=0.07 if suffixes == ('', '') else 0.09, top=0.91,
                        wspace=0.14, hspace=0.2)
    paths = _save(fig, out, stem, formats, dpi)
    npz = out / f'{stem}_data.npz'
    np.savez_compressed(npz, **arrays)
    return paths + [npz]


def paper_figure_stem(number: int, actuator: str = DEFAULT_ACTUATOR) -> str:
    """File stem of paper figure ``number``: ``fig4_paper_3rpr_1prpr``, ``fig4_paper_3rpr_1prpr_slider1``, ...

    The default actuator keeps the plain stem; any other appends ``_<actuator>``.

    Raises
    ------
    InputError
        ``number`` is not 3 or 4 (naming ``figures``).
    """
    stem = PAPER_FIGURE_NUMBERS[_paper_figure_numbers([number])[0]]
    return stem if actuator == DEFAULT_ACTUATOR else f'{stem}_{actuator}'


def _paper_figure_numbers(figures: Sequence[int]) -> list:
    """Validated figure numbers, duplicates dropped, order kept."""
    valid = sorted(PAPER_FIGURE_NUMBERS)
    if isinstance(figures, (str, bytes)) or not hasattr(figures, '__iter__'):
        raise InputError(f'figures: expected a sequence of figure numbers from {valid}, got {figures!r}')
    out = []
    for n in figures:
        if isinstance(n, (bool, np.bool_)) or not isinstance(n, (int, np.integer)) or int(n) not in valid:
            raise InputError(f'figures: {n!r} is not one of {valid}')
        if int(n) not in out:
            out.append(int(n))
    if not out:
        raise InputError(f'figures: nothing to draw (choose from {valid})')
    return out


def paper_figures(out_dir: str | Path, formats: Sequence[str] = IMAGE_FORMATS, actuator: str = DEFAULT_ACTUATOR,
                  position: Sequence[float] = (0.0, 0.0), dpi: int = PAPER_DPI, row_limits: str = 'auto',
                  figures: Sequence[int] = (3, 4)) -> dict:
    """Regenerate the paper's Figures 3 and/or 4 (both formulations); returns ``{stem: [paths]}``.

    Parameters
    ----------
    figures : sequence of {3, 4}
        Figures to draw (default both).
    actuator : str
        Actuator of the red/green sub-polytopes; it must be an actuator of every chosen figure's
        robot (``slider1`` is one of Figure 4's robot only). Checked for all figures before any is
        drawn. Files of a non-default actuator are named by :func:`paper_figure_stem`.

    Raises
    ------
    InputError
        A figure number outside {3, 4} (naming ``figures``), or an actuator that some chosen figure's
        robot lacks (naming ``actuator``, the figure and the figures that have it).
    """
    numbers = _paper_figure_numbers(figures)
    robots = {n: load_robot(PAPER_FIGURES[PAPER_FIGURE_NUMBERS[n]][0]) for n in PAPER_FIGURE_NUMBERS}
    for n in numbers:
        names = robots[n].actuator_names
        if actuator not in names:
            having = [k for k in sorted(robots) if actuator in robots[k].actuator_names]
            hint = f'; figures with it: {having}' if having else ''
            raise InputError(f'actuator: {actuator!r} is not an actuator of Figure {n} ({robots[n].name}: '
                             f'{list(names)}){hint}')
    out = {}
    for n in numbers:
        phis = PAPER_FIGURES[PAPER_FIGURE_NUMBERS[n]][1]
        data = paper_figure_data(robots[n], phis, FORMULATIONS, position=position, actuator=actuator,
                                 row_limits=row_limits)
        stem = paper_figure_stem(n, actuator)
        out[stem] = render_paper_figure(data, out_dir, stem, formats, dpi)
    return out


# ======================================================================================================
# Closure interval vs slider coordinate
# ======================================================================================================

@dataclass(frozen=True)
class ClosureCurve:
    """Orientation intervals with wrench closure as a function of one slider's coordinate.

    Attributes
    ----------
    robot, slider, formulation : str
    position : ndarray (2,)
        Platform position (m).
    base_sliders : ndarray (k,)
        Coordinates of the other sliders (m).
    coordinates : ndarray (N,)
        Slider coordinates swept (m), the home coordinate included.
    intervals : list of list of [lo, hi]
        Closure intervals (rad) at each coordinate (:func:`~rcdpr_ros.core.aws.closure_intervals`).
    home : float
        Home coordinate of the slider (m).
    phi_range : tuple
        Orientation range searched (rad).
    """

    robot: str
    slider: str
    formulation: str
    position: np.ndarray
    base_sliders: np.ndarray
    coordinates: np.ndarray
    intervals: list
    home: float
    phi_range: tuple

    def at(self, coordinate: float) -> list:
        """Intervals at the swept coordinate nearest to ``coordinate``."""
        return self.intervals[int(np.argmin(np.abs(self.coordinates - coordinate)))]

    def widths(self) -> np.ndarray:
        """Total closure width (rad) at each coordinate."""
        return np.array([sum(b - a for a, b in iv) for iv in self.intervals])


def closure_curve(robot: Robot | str, slider: str, position: Sequence[float] = (0.0, 0.0), samples: int = 41,
                  formulation: str = 'statics', sliders: Any = None,
                  phi_range: Sequence[float] = (-np.pi / 2, np.pi / 2)) -> ClosureCurve:
    """Closure intervals at ``position`` while ``slider`` sweeps its rail (others at ``sliders`` / home)."""
    robot = load_robot(robot) if isinstance(robot, str) else robot
    if slider not in robot.slider_names:
        raise InputError(f'slider: {slider!r} is not one of {list(robot.slider_names)}')
    if not isinstance(samples, (int, np.integer)) or samples < 2:
        raise InputError(f'samples: must be an integer >= 2, got {samples!r}')
    j = robot.slider_names.index(slider)
    base = robot.home_sliders() if sliders is None else np.asarray(sliders, dtype=float).copy()
    home = float(robot.slider_home[j])
    coords = np.unique(np.append(np.linspace(robot.slider_travel_min[j], robot.slider_travel_max[j], samples), home))
    intervals = []
    for s in coords:
        cfg = base.copy()
        cfg[j] = s
        intervals.append(closure_intervals(robot, position, cfg, formulation, phi_range=tuple(phi_range)))
    return ClosureCurve(robot=robot.name, slider=slider, formulation=formulation,
                        position=np.asarray(position, dtype=float), base_sliders=base, coordinates=coords,
                        intervals=intervals, home=home, phi_range=tuple(float(p) for p in phi_range))


def render_closure_figure(curves: Sequence[ClosureCurve], out_dir: str | Path, stem: str,
                          formats: Sequence[str] = IMAGE_FORMATS, dpi: int = 110) -> list:
    """Plot closure interval bounds vs slider coordinate (one band per formulation); writes a CSV too."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    fig = _figure(6.4, 4.2)
    ax = fig.add_subplot(1, 1, 1)
    colors = {'statics': '#4c72b0', 'paper': '#dd8452'}
    rows = []
    for curve in curves:
        col = colors.get(curve.formulation, '#555555')
        depth = max((len(iv) for iv in curve.intervals), default=0)
        for n in range(depth):
            lo = np.array([iv[n][0] if n < len(iv) else np.nan for iv in curve.intervals])
            hi = np.array([iv[n][1] if n < len(iv) else np.nan for iv in curve.intervals])
            ax.fill_between(curve.coordinates, lo, hi, color=col, alpha=0.25, linewidth=0,
                            label=f'{curve.formulation}: closure' if n == 0 else None)
            ax.plot(curve.coordinates, lo, color=col, lw=1.2)
            ax.plot(curve.coordinates, hi, color=col, lw=1.2)
        for s, iv in zip(curve.coordinates, curve.intervals):
            rows.append([curve.formulation, f'{s:.9g}', ';'.join(f'{a:.9g}:{b:.9g}' for a, b in iv)])
    if curves:
        c0 = curves[0]
        ax.axvline(c0.home, color='k', ls='--', lw=0.8, label=f'home ({c0.home:g} m)')
        ax.set_ylim(c0.phi_range)
        ax.set_title(f'{c0.robot}: orientations with wrench closure at ({c0.position[0]:g}, '
                     f'{c0.position[1]:g}) m vs {c0.slider}', fontsize=9)
        ax.set_xlabel(f'{c0.slider} coordinate [m]')
    ax.set_ylabel('platform orientation $\\phi$ [rad]')
    ax.grid(True, lw=0.3)
    ax.legend(fontsize=7, loc='best')
    fig.tight_layout()
    paths = _save(fig, out, stem, formats, dpi)
    path_csv = out / f'{stem}.csv'
    with path_csv.open('w', newline='') as fh:
        wr = csv.writer(fh)
        wr.writerow(['formulation', 'slider_coordinate_m', 'closure_intervals_rad'])
        wr.writerows(rows)
    return paths + [path_csv]


# ======================================================================================================
# Workspace heatmaps
# ======================================================================================================

def _workspace_legend(fig: Any, closure: bool) -> None:
    """Figure legend of the heatmaps: grey cells and the black boundary line."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch
    boundary = ('boundary of wrench closure (feasible side: margin > 0)' if closure
                else 'margin = 0: boundary of the wrench-feasible poses')
    handles = [Patch(facecolor='#d6604d', edgecolor='none', label='margin < 0: required set not available'),
               Patch(facecolor=_EXCLUDED, edgecolor='none',
                     label='excluded, not evaluated: platform outside the frame or a cable outside its length limits'),
               Patch(facecolor='#4393c3', edgecolor='none', label='margin > 0 (white: 0, round-off included)'),
               Line2D([], [], color='k', lw=1.0, label=boundary)]
    fig.legend(handles=handles, loc='lower center', ncol=2, fontsize=8, frameon=False, bbox_to_anchor=(0.47, 0.0))


def _margin_colours(maps: Sequence[WorkspaceMap]) -> tuple:
    """The margins as drawn (round-off set to 0), the smallest drawn value, and the colour norm and map
    shared by every panel: white at 0, red below, blue above (only one half where all margins share a
    sign); excluded cells are grey."""
    from matplotlib import colormaps
    from matplotlib.colors import ListedColormap, Normalize, TwoSlopeNorm
    # Round-off (|margin| below the feasibility tolerance) is drawn as 0: with T_min = 0 and the zero
    # wrench, poses without closure have margins of +-1e-17 that would otherwise set the colour range.
    shown = [np.where(np.abs(m.margin) <= abs(m.threshold), 0.0, m.margin) for m in maps]
    finite = np.concatenate([np.where(m.evaluated & np.isfinite(v), v, np.nan).ravel() for m, v in zip(maps, shown)])
    finite = finite[np.isfinite(finite)]
    vmin = float(finite.min()) if finite.size else -1.0
    vmax = float(finite.max()) if finite.size else 1.0
    base = colormaps['RdBu']
    if vmin < 0 < vmax:  # white at 0, red below, blue above
        norm, cmap = TwoSlopeNorm(vmin=vmin, vcenter=0.0, vmax=vmax), base
    elif vmin >= 0:      # nothing negative: the blue half, white at 0
        norm, cmap = Normalize(0.0, max(vmax, 1e-300)), ListedColormap(base(np.linspace(0.5, 1.0, 128)))
    else:                # nothing positive: the red half, white at 0
        norm, cmap = Normalize(vmin, 0.0), ListedColormap(base(np.linspace(0.0, 0.5, 128)))
    return shown, vmin, norm, cmap.with_extremes(bad=_EXCLUDED)


def render_workspace_maps(maps: Sequence[WorkspaceMap], out_dir: str | Path, stem: str,
                          formats: Sequence[str] = ('png',), dpi: int = 100, max_slices: int = MAX_SLICES) -> list:
    """Heatmaps of capacity margin: one row per map, a panel per orientation slice and a union panel.

    The union panel shows the largest margin over the orientations (a position is feasible if some
    orientation is). Colours: red where the margin is negative (the required set is not available),
    blue where it is positive, white around 0; grey cells are excluded poses (platform outside the
    frame, or a cable outside its length limits), which are not evaluated. The black line is the
    feasibility boundary, the margin at :attr:`~rcdpr_ros.core.workspace.WorkspaceMap.threshold`:
    ``margin = 0`` (within round-off) for a required box, the edge of wrench closure for the default
    zero wrench. A legend under the panels says so; the colour bar is labelled as a wrench-space
    distance (it mixes N and N m). With more than ``max_slices`` orientations, evenly spaced slices
    are drawn (the union always uses all of them).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if not maps:
        raise InputError('maps: nothing to draw')
    if not isinstance(max_slices, (int, np.integer)) or max_slices < 1:
        raise InputError(f'max_slices: must be an integer >= 1, got {max_slices!r}')
    nphi = maps[0].grid.phi.size
    show = np.unique(np.linspace(0, nphi - 1, min(nphi, max_slices)).round().astype(int))
    n_cols = show.size + 1
    fig = _figure(2.8 * n_cols + 1.2, 2.7 * len(maps) + 0.9)
    shown, vmin, norm, cmap = _margin_colours(maps)
    im = None
    for r, (wmap, margin) in enumerate(zip(maps, shown)):
        g = wmap.grid
        level = wmap.threshold
        extent = (g.x[0] - g.cell[0] / 2, g.x[-1] + g.cell[0] / 2, g.y[0] - g.cell[1] / 2, g.y[-1] + g.cell[1] / 2)
        panels = [(margin[:, :, k], wmap.evaluated[:, :, k], f'$\\phi$ = {g.phi[k]:+.2f} rad', wmap.feasible_area()[k])
                  for k in show]
        panels.append((np.where(wmap.evaluated, margin, -np.inf).max(axis=2), wmap.evaluated.any(axis=2),
                       'union over $\\phi$ (max margin)', wmap.union_area()))
        for c, (m, ev, title, area) in enumerate(panels):
            ax = fig.add_subplot(len(maps), n_cols, r * n_cols + c + 1)
            data = np.where(ev, np.maximum(m, vmin), np.nan)
            im = ax.imshow(np.ma.masked_invalid(data).T, origin='lower', extent=extent, cmap=cmap, norm=norm,
                           interpolation='nearest', aspect='equal')
            vals = data[np.isfinite(data)]
            if vals.size and vals.min() < level < vals.max() and min(g.x.size, g.y.size) > 1:
                ax.contour(g.x, g.y, np.ma.masked_invalid(data).T, levels=[level], colors='k', linewidths=0.8,
                           linestyles='solid')
            ax.set_title(f'{wmap.slider_mode} sliders, {title}\nfeasible {area:.3g} m$^2$', fontsize=8)
            ax.tick_params(labelsize=7)
            if r == len(maps) - 1:
                ax.set_xlabel('x [m]', fontsize=8)
            if c == 0:
                ax.set_ylabel('y [m]', fontsize=8)
    m0 = maps[0]
    req = m0.required
    closure = m0.threshold > 0
    what = ('required wrench: zero (feasible = wrench closure)' if closure else
            f'required box [{", ".join(f"{v:g}" for v in req.center - req.half_widths)}] .. '
            f'[{", ".join(f"{v:g}" for v in req.center + req.half_widths)}] (N, N, N m)')
    fig.suptitle(f'{m0.robot} ({m0.formulation}): capacity margin, {what}', fontsize=9)
    height = fig.get_figheight()
    fig.subplots_adjust(left=0.05, right=0.88, bottom=0.1 + 0.5 / height, top=1.0 - 0.75 / height, wspace=0.25,
                        hspace=0.45)
    _workspace_legend(fig, closure)
    cax = fig.add_axes([0.905, 0.18, 0.012, 0.62])
    cb = fig.colorbar(im, cax=cax)
    cb.set_label('capacity margin: a distance in wrench space\n(forces in N and moment in N m, mixed)', fontsize=7)
    cb.ax.tick_params(labelsize=7)
    return _save(fig, out, stem, formats, dpi)
