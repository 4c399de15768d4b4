"""Figures and the reproduction report: files exist AND the plotted data / printed numbers match the core."""
import csv
import itertools
import json
import re
import struct
from pathlib import Path

import numpy as np
import pytest

from rcdpr_ros.analysis.figures import (PAPER_DPI, PAPER_FIGURES, closure_curve, facet_polygons, paper_figure_data,
                                        paper_figure_stem, paper_figures, render_closure_figure, render_paper_figure,
                                        render_workspace_maps)
from rcdpr_ros.analysis.report import EXTENSION_REQUIRED, build_report, render_markdown
from rcdpr_ros.cli import main
from rcdpr_ros.core.aws import available_wrench_set, closure_intervals
from rcdpr_ros.core.errors import InputError
from rcdpr_ros.core.robot import load_robot
from rcdpr_ros.core.workspace import compare_workspaces, sweep_workspace, workspace_grid

PNG_MAGIC = b'\x89PNG\r\n\x1a\n'
REPO = Path(__file__).resolve().parents[1]

#: Every claim of the report and its verdict (a change of any verdict must be deliberate).
VERDICTS = {
    '3.2-case1-rank': 'fails',
    '4-setup': 'holds',
    '4.1-vertex-count': 'holds',
    '4.1-symmetry': 'holds',
    '4.1-internal-vertices': 'holds',
    '4.1-mz-shift': 'holds',
    '4.1-moment-direction': 'holds',
    '4.1-extreme-orientation': 'holds',
    '4.1-hypercubes': 'holds',
    '4.1-cuboidal': 'holds (as a parallelepiped)',
    '4.1-256-vertices': 'holds as a combination count (32 hull vertices)',
    '4.2-16-vertices': 'inconsistent text',
    '4.2-lower-limit': 'holds (statics only)',
    '4.2-lowest-vertex': 'holds (statics only)',
    '4.2-asymmetry': 'fails',
    '4.2-single-base-gain': 'holds (paper model only)',
    '5-redundancy-gain': 'holds (paper model only)',
}

# paper_4rpr written out by hand (config/robots/paper_4rpr.yaml): exit points at the frame corners (sliders
# at home), attachments at the platform corners of the same quadrant. Independent of the core's Jacobians.
EXITS_4RPR = np.array([[0.5, 0.5], [-0.5, 0.5], [-0.5, -0.5], [0.5, -0.5]])
ATTACH_4RPR = np.array([[0.195, 0.08], [-0.195, 0.08], [-0.195, -0.08], [0.195, -0.08]])


def columns_4rpr(phi):
    """Cable wrench columns (f_x, f_y, m_z) of paper_4rpr at the frame centre, world frame, (3, 4)."""
    c, s = np.cos(phi), np.sin(phi)
    b = ATTACH_4RPR @ np.array([[c, s], [-s, c]])     # rotated attachments (rows R b_i)
    u = EXITS_4RPR - b
    u /= np.linalg.norm(u, axis=1)[:, None]
    return np.vstack([u.T, b[:, 0] * u[:, 1] - b[:, 1] * u[:, 0]])


def zonotope_volume(w):
    """Volume of {W x : 0 <= x <= 1}: the sum of |det| over the column triples."""
    return sum(abs(np.linalg.det(w[:, list(t)])) for t in itertools.combinations(range(w.shape[1]), 3))


def has_closure(w):
    """A 3x4 full-rank matrix has wrench closure iff its null vector has entries of one strict sign."""
    n = np.linalg.svd(w)[2][-1]
    return bool(np.all(n > 1e-12) or np.all(n < -1e-12))


def sorted_rows(a):
    a = np.asarray(a, dtype=float).reshape(-1, 3)
    return a[np.lexsort(np.round(a, 9).T[::-1])]


@pytest.fixture(scope='module')
def fig3(tmp_path_factory):
    out = tmp_path_factory.mktemp('fig3')
    name, phis = PAPER_FIGURES['fig3_paper_4rpr']
    data = paper_figure_data(name, phis)
    paths = render_paper_figure(data, out, 'fig3', formats=('png', 'svg'))
    return data, paths


def test_paper_figure_files_exist_and_plotted_vertices_match_the_core(fig3):
    data, paths = fig3
    png, svg, npz = paths
    assert png.read_bytes()[:8] == PNG_MAGIC and png.stat().st_size > 20000
    assert b'<svg' in svg.read_bytes()[:2000]
    robot = load_robot('paper_4rpr')
    with np.load(npz) as d:
        assert list(d['formulations']) == ['paper', 'statics']
        np.testing.assert_allclose(d['orientations'], [0.0, -0.35, 0.35])
        for r, form in enumerate(('paper', 'statics')):
            for c, phi in enumerate((0.0, -0.35, 0.35)):
                poly = available_wrench_set(robot, [0.0, 0.0, phi], None, form)
                key = f'r{r}c{c}'
                np.testing.assert_allclose(sorted_rows(d[f'{key}_aws_vertices']), sorted_rows(poly.vertices),
                                           atol=1e-12)
                for at in ('max', 'min'):
                    sub = poly.with_actuator_fixed('cable1', at)
                    np.testing.assert_allclose(sorted_rows(d[f'{key}_{at}_vertices']), sorted_rows(sub.vertices),
                                               atol=1e-12)
                assert len(d[f'{key}_aws_vertices']) == 14
                # Every drawn vertex lies inside the shared axis limits.
                v = d[f'{key}_aws_vertices']
                assert np.all(v >= d['limits'][:, 0]) and np.all(v <= d['limits'][:, 1])
        # At phi = 0 the two coincident internal images sit at the origin (drawn as one ring).
        np.testing.assert_allclose(d['r0c0_internal_points'], [[0.0, 0.0, 0.0]], atol=1e-12)


def png_size(path):
    """(width, height) in pixels from the PNG header."""
    return struct.unpack('>II', path.read_bytes()[16:24])


def test_paper_figure_is_readable_legend_ticks_dpi_and_volume_unit(fig3):
    data, (png, svg, npz) = fig3
    assert PAPER_DPI == 150
    width, height = png_size(png)
    assert width == round(4.4 * 3 * PAPER_DPI) and height == round((4.2 * 2 + 1.0) * PAPER_DPI)
    text = svg.read_text()
    for label in ('AWS (available wrench set)', 'cable1 at its maximum', 'cable1 at its minimum', 'hull vertices',
                  'internal images (extreme combinations inside the hull)', 'axis limits shared by all panels'):
        assert label in text, label
    # Tick labels (numbers) are at least 8 pt (SVG px at 72 dpi are points).
    # (matplotlib >= 3.7 writes "font-size: 8px", 3.6 "font: 8px 'DejaVu Sans', ...")
    ticks = re.findall(r'<text style="font(?:-size)?: ([0-9.]+)px[^>]*>([\u2212\-0-9.]+)\s*<', text)
    assert len(ticks) > 50 and min(float(size) for size, _ in ticks) >= 8.0
    # Volume unit in the titles: N^3 m (mathtext superscript: the "3" is its own text element).
    assert text.count('V = 0.843 N') == 2 and text.count('V = 0.736 N') == 4


def test_squashed_statics_row_gets_its_own_axis_limits(tmp_path):
    name, phis = PAPER_FIGURES['fig4_paper_3rpr_1prpr']
    data = paper_figure_data(name, phis)
    assert not data.rows_share_limits
    np.testing.assert_array_equal(data.limits_of_row(0), data.limits)        # the paper row spans the figure
    own = data.limits_of_row(1)
    assert (own[2, 1] - own[2, 0]) < 0.5 * (data.limits[2, 1] - data.limits[2, 0])   # m_z range of statics
    for r, row in enumerate(data.panels):
        lim = data.limits_of_row(r)
        for panel in row:
            v = panel.polytope.images
            assert np.all(v >= lim[:, 0]) and np.all(v <= lim[:, 1])
    shared = paper_figure_data(name, phis, row_limits='shared')
    assert shared.rows_share_limits
    paths = render_paper_figure(data, tmp_path, 'fig4', formats=('svg',))
    assert 'axis limits per row' in paths[0].read_text()
    with np.load(paths[1]) as d:
        np.testing.assert_array_equal(d['row_limits'][1], own)
    # Figure 3: both rows are the plain 4-RPR, so 'auto' keeps one set of limits.
    name, phis = PAPER_FIGURES['fig3_paper_4rpr']
    assert paper_figure_data(name, phis).rows_share_limits
    with pytest.raises(InputError, match='row_limits'):
        paper_figure_data(name, phis, row_limits='tight')


def test_facet_polygons_are_the_hull_facets(fig3):
    data, _ = fig3
    for panel in (data.panels[0][0], data.panels[1][2]):
        poly = panel.polytope
        facets = facet_polygons(poly)
        assert len(facets) == poly.A.shape[0] == 12
        corners = np.unique(np.round(np.vstack(facets), 9), axis=0)
        np.testing.assert_allclose(sorted_rows(corners), sorted_rows(poly.vertices), atol=1e-9)
        for f, a, b in zip(facets, poly.A, poly.b):
            np.testing.assert_allclose(f @ a, b, atol=1e-9)
    # A sub-polytope of the 5-actuator robot in the paper model is still full-dimensional (4 generators).
    sub = paper_figure_data('paper_3rpr_1prpr', [0.4], ['paper']).panels[0][0].at_max
    assert len(sub.facets) >= 6 and sub.volume > 0


# paper_3rpr_1prpr, chain 1 by hand: exit point A_1 = slider1 at home (0.5, 0.5) on the top rail (direction
# +x), attachment b_1 = (0.195, 0.08) in the platform frame; slider force -0.1..0.1 N, tension 0..1 N.
A1, B1, SLIDER1_FORCE = np.array([0.5, 0.5]), np.array([0.195, 0.08]), 0.1
SLIDER_STEM = 'fig4_paper_3rpr_1prpr_slider1'


def slider1_statics_cap(phi):
    """statics: |c_1 T_1| <= 0.1 N with c_1 the rail (x) component of cable 1's unit direction (N)."""
    c, s = np.cos(phi), np.sin(phi)
    u = A1 - np.array([c * B1[0] - s * B1[1], s * B1[0] + c * B1[1]])
    return SLIDER1_FORCE / abs(u[0] / np.linalg.norm(u))


def distance_to(points, targets):
    """Distance of each row of ``points (V, 3)`` to the nearest row of ``targets (T, 3)``."""
    return np.linalg.norm(points[:, None, :] - targets[None, :, :], axis=2).min(axis=1)


def test_slider_coloured_figure4_fixes_slider1_at_its_limits_in_the_paper_row():
    """The committed slider1 variant of Figure 4: red/green are slider1 at +-0.1 N, statics has none."""
    assert paper_figure_stem(4, 'slider1') == SLIDER_STEM and paper_figure_stem(4) == 'fig4_paper_3rpr_1prpr'
    robot = load_robot('paper_3rpr_1prpr')
    cables = np.array(list(itertools.product((0.0, 1.0), repeat=4)))       # the 16 cable combinations
    name, phis = PAPER_FIGURES['fig4_paper_3rpr_1prpr']
    data = paper_figure_data(name, phis, actuator='slider1')
    with np.load(REPO / 'docs' / 'figures' / f'{SLIDER_STEM}_data.npz') as d:
        assert str(d['actuator']) == 'slider1' and list(d['formulations']) == ['paper', 'statics']
        for c, phi in enumerate(phis):
            w = available_wrench_set(robot, [0.0, 0.0, phi], None, 'paper').generators   # (3, 5), slider1 last
            at = {'max': cables @ w[:, :4].T + SLIDER1_FORCE * w[:, 4],
                  'min': cables @ w[:, :4].T - SLIDER1_FORCE * w[:, 4]}
            red, green = d[f'r0c{c}_max_vertices'], d[f'r0c{c}_min_vertices']
            assert len(red) == len(green) == 14
            # Every red vertex is a combination with slider1 at +0.1 N, none with it at -0.1 N; green the reverse.
            assert distance_to(red, at['max']).max() < 1e-9 and distance_to(red, at['min']).min() > 1e-3
            assert distance_to(green, at['min']).max() < 1e-9 and distance_to(green, at['max']).min() > 1e-3
            # So red is green moved by (0.1 - (-0.1)) N times slider1's column.
            np.testing.assert_allclose(sorted_rows(red), sorted_rows(green + 2 * SLIDER1_FORCE * w[:, 4]), atol=1e-9)
            assert d[f'r0c{c}_aws_vertices'].shape == (22, 3)
            # The statics row: no sub-polytopes, and the note gives cable 1's cap 0.1 N / |c_1|.
            assert d[f'r1c{c}_max_vertices'].shape == d[f'r1c{c}_min_vertices'].shape == (0, 3)
            cap = slider1_statics_cap(phi)
            assert str(d['notes'][1, c]) == f'statics: slider1 is not a generator; it caps cable1 at {cap:.3f} N'
            assert str(d['notes'][0, c]) == ''
            statics = data.panels[1][c]
            assert statics.at_max is None and statics.at_min is None
            assert statics.polytope.upper[0] == pytest.approx(cap, rel=1e-12)
            # The committed file is what the code draws today.
            for r, row in enumerate(data.panels):
                np.testing.assert_allclose(d[f'r{r}c{c}_aws_vertices'], row[c].aws.vertices, atol=1e-12)
            np.testing.assert_allclose(red, data.panels[0][c].at_max.vertices, atol=1e-12)
    # slider1's column at phi = 0 (paper model): (-d_y, d_x, l + b . d), d the unit attachment-to-exit direction.
    u = A1 - B1
    length = np.linalg.norm(u)
    col = np.array([-u[1], u[0], length ** 2 + B1 @ u]) / length
    np.testing.assert_allclose(available_wrench_set(robot, [0, 0, 0], None, 'paper').generators[:, 4], col, atol=1e-12)
    assert [round(slider1_statics_cap(p), 3) for p in phis] == [0.170, 0.200, 0.141]
    # The red and green parts: 73 % of the AWS at phi = 0, each.
    p0 = data.panels[0][0]
    assert p0.at_max.volume == pytest.approx(p0.at_min.volume, rel=1e-9)
    assert p0.at_max.volume / p0.aws.volume == pytest.approx(0.7294, abs=1e-4)


def test_figure_paper_cli_draws_chosen_figures_and_names_non_default_actuator_files(tmp_path, capsys):
    out = tmp_path / 'slider'
    assert main(['figure', 'paper', '--figures', '4', '--actuator', 'slider1', '--formats', 'svg', '--out', str(out),
                 '--json']) == 0
    files = json.loads(capsys.readouterr().out)
    assert list(files) == [SLIDER_STEM]
    assert sorted(p.name for p in out.iterdir()) == [f'{SLIDER_STEM}.svg', f'{SLIDER_STEM}_data.npz']
    text = (out / f'{SLIDER_STEM}.svg').read_text()
    for label in ('slider1 at its maximum (+0.1 N, paper row)', 'slider1 at its minimum (-0.1 N, paper row)',
                  'statics: slider1 is not a generator; it caps cable1 at 0.170 N'):
        assert label in text, label
    with np.load(out / f'{SLIDER_STEM}_data.npz') as d:
        assert d['r1c2_max_vertices'].shape == (0, 3) and d['r0c2_max_vertices'].shape == (14, 3)
    # --figures 3: Figure 3 only, the default stem and no notes.
    out3 = tmp_path / 'fig3'
    assert main(['figure', 'paper', '--figures', '3', '--formats', 'svg', '--out', str(out3)]) == 0
    assert sorted(p.name for p in out3.iterdir()) == ['fig3_paper_4rpr.svg', 'fig3_paper_4rpr_data.npz']
    with np.load(out3 / 'fig3_paper_4rpr_data.npz') as d:
        assert 'notes' not in d.files and 'actuator' not in d.files
    assert 'paper row' not in (out3 / 'fig3_paper_4rpr.svg').read_text()
    capsys.readouterr()
    # Bad input: exit code 2, a message naming the field, nothing written.
    bad = tmp_path / 'bad'
    for argv, message in ((['--figures', '5'], 'figures: 5 is not one of [3, 4]'),
                          (['--actuator', 'slider1'], "actuator: 'slider1' is not an actuator of Figure 3"),
                          (['--figures', '4', '--actuator', 'slider9'],
                           "actuator: 'slider9' is not an actuator of Figure 4")):
        assert main(['figure', 'paper', *argv, '--out', str(bad)]) == 2
        assert message in capsys.readouterr().err, argv
    assert not bad.exists()
    with pytest.raises(InputError, match='figures: nothing to draw'):
        paper_figures(bad, figures=[])
    with pytest.raises(InputError, match="figures: '4' is not one of"):
        paper_figures(bad, figures=['4'])


def test_closure_curve_at_home_equals_closure_intervals_at_home(tmp_path):
    robot = load_robot('paper_3rpr_1prpr')
    curves = [closure_curve(robot, 'slider1', samples=5, formulation=f) for f in ('statics', 'paper')]
    for c in curves:
        assert c.home == 0.5 and c.home in c.coordinates
        expected = closure_intervals(robot, [0.0, 0.0], robot.home_sliders(), c.formulation)
        np.testing.assert_allclose(c.at(c.home), expected, atol=1e-12)
        # Elsewhere the slider coordinate is actually applied.
        s = robot.home_sliders().copy()
        s[0] = c.coordinates[1]
        np.testing.assert_allclose(c.intervals[1], closure_intervals(robot, [0.0, 0.0], s, c.formulation), atol=1e-12)
    assert curves[0].widths()[-1] == pytest.approx(2 * 0.396, abs=2e-3)
    paths = render_closure_figure(curves, tmp_path, 'closure', formats=('png',))
    assert paths[0].read_bytes()[:8] == PNG_MAGIC
    with open(paths[1]) as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == sum(len(c.coordinates) for c in curves)


def test_figure_closure_cli_json(tmp_path, capsys):
    code = main(['figure', 'closure', 'paper_4rpr', '--slider', 'slider2', '--samples', '3', '--formulation',
                 'statics', '--out', str(tmp_path), '--json'])
    assert code == 0
    out = json.loads(capsys.readouterr().out)
    robot = load_robot('paper_4rpr')
    curve = out['curves'][0]
    k = curve['coordinates'].index(curve['home'])
    np.testing.assert_allclose(curve['intervals'][k], closure_intervals(robot, [0, 0], None, 'statics'), atol=1e-12)
    assert (tmp_path / 'closure_paper_4rpr_slider2.png').is_file()
    assert main(['figure', 'closure', 'paper_4rpr', '--slider', 'slider9', '--out', str(tmp_path)]) == 2


def test_workspace_heatmap_explains_grey_cells_the_boundary_and_the_margin_units(tmp_path, capsys):
    robot = load_robot('paper_4rpr')
    g = workspace_grid(robot, 6, 6, [-0.4, -0.2, 0.0, 0.2, 0.4])
    boxed = sweep_workspace(robot, g, required=EXTENSION_REQUIRED['paper_4rpr'])
    (svg,) = render_workspace_maps([boxed], tmp_path, 'box', formats=('svg',), max_slices=2)
    text = svg.read_text()
    assert 'excluded, not evaluated: platform outside the frame or a cable outside its length limits' in text
    assert 'margin = 0: boundary of the wrench-feasible poses' in text
    assert 'capacity margin: a distance in wrench space' in text and 'forces in N and moment in N m, mixed' in text
    assert text.count('fixed sliders, ') == 3                    # 2 orientation panels + the union
    closure = sweep_workspace(robot, g)                           # default: zero wrench, wrench closure
    (svg,) = render_workspace_maps([closure], tmp_path, 'closure', formats=('svg',))
    text = svg.read_text()
    assert 'boundary of wrench closure (feasible side: margin &gt; 0)' in text and 'feasible = wrench closure' in text
    assert text.count('fixed sliders, ') == 6
    with pytest.raises(InputError, match='max_slices'):
        render_workspace_maps([closure], tmp_path, 'bad', max_slices=0)
    # The CLI passes --max-slices on.
    assert main(['workspace', 'paper_4rpr', '--grid', '4', '4', '--phi-range', '-0.4', '0.4', '5', '--max-slices', '2',
                 '--formats', 'svg', '--quiet', '--out', str(tmp_path / 'cli')]) == 0
    assert (tmp_path / 'cli' / 'workspace_paper_4rpr_fixed.svg').read_text().count('fixed sliders, ') == 3
    assert main(['workspace', 'paper_4rpr', '--grid', '4', '4', '--max-slices', '0', '--quiet',
                 '--out', str(tmp_path / 'cli')]) == 2
    capsys.readouterr()


def test_workspace_heatmap_is_written(tmp_path):
    robot = load_robot('paper_4rpr')
    g = workspace_grid(robot, 5, 5, [0.0, 0.2])
    maps = [sweep_workspace(robot, g, required=EXTENSION_REQUIRED['paper_4rpr'])]
    maps.append(sweep_workspace(robot, g, required=EXTENSION_REQUIRED['paper_4rpr'], sliders='optimal', budget=100))
    (png,) = render_workspace_maps(maps, tmp_path, 'ws')
    assert png.read_bytes()[:8] == PNG_MAGIC and png.stat().st_size > 10000


@pytest.fixture(scope='module')
def report():
    return build_report(workspace_grid_size=(5, 5), workspace_orientations=(0.0, 0.3), workspace_budget=100)


def test_report_rows_match_the_core(report):
    r4, r5, r8 = load_robot('paper_4rpr'), load_robot('paper_3rpr_1prpr'), load_robot('paper_4prpr')
    for form in ('paper', 'statics'):
        p4 = available_wrench_set(r4, [0, 0, 0], None, form)
        v = report.claim('4.1-vertex-count').values[form]
        assert (v['images'], v['hull_vertices']) == (p4.n_images, p4.n_hull_vertices) == (16, 14)
        p5 = available_wrench_set(r5, [0, 0, 0], None, form)
        assert report.claim('4.2-16-vertices').values[form]['images'] == p5.n_images
        p8 = available_wrench_set(r8, [0, 0, 0], None, form)
        assert report.claim('4.1-256-vertices').values[form]['images'] == p8.n_images
        assert report.claim('4.2-single-base-gain').values[form]['ratio'] == pytest.approx(p5.volume / p4.volume)
        assert (report.claim('4.1-extreme-orientation').values[form]['closure']
                == closure_intervals(r4, [0, 0], None, form))
        low = available_wrench_set(r5, [0, 0, -0.4], None, form)
        assert report.claim('4.2-lowest-vertex').values[form]['min_mz'] == pytest.approx(low.vertices[:, 2].min())
    assert report.claim('4.2-16-vertices').values['paper']['images'] == 32  # 2^5, not the text's 16
    assert report.claim('4.2-16-vertices').verdict == 'inconsistent text'
    assert report.claim('3.2-case1-rank').values['rank_theta2_zero'] == 3
    assert report.claim('3.2-case1-rank').values['rank_both_zero'] == 2
    assert report.claim('3.2-case1-rank').verdict == 'fails'
    assert report.claim('4.1-symmetry').verdict == 'holds'
    assert report.claim('4.2-lower-limit').verdict == 'holds (statics only)'


def test_every_verdict_is_pinned(report):
    assert {c.key: c.verdict for c in report.claims} == VERDICTS
    summary = {}
    for v in VERDICTS.values():
        summary[v] = summary.get(v, 0) + 1
    text = render_markdown(report)
    assert 'Summary: ' + ', '.join(f'{n} {v}' for v, n in sorted(summary.items())) + '.' in text
    for c in report.claims:
        assert f'**{c.verdict}**' in text


def test_report_numbers_match_independent_references(report):
    # AWS volume of the 4-RPR at phi = 0: the zonotope volume of the hand-built columns, T in [0, 1] N.
    w0 = columns_4rpr(0.0)
    assert zonotope_volume(w0) == pytest.approx(0.8427, abs=5e-5)
    for form in ('paper', 'statics'):   # (locked sliders: both formulations are the plain 4-RPR)
        assert report.claim('4.2-single-base-gain').values[form]['volume_4rpr'] == pytest.approx(zonotope_volume(w0),
                                                                                                 rel=1e-9)
        assert report.claim('5-redundancy-gain').values[form]['volume_4rpr'] == pytest.approx(zonotope_volume(w0),
                                                                                              rel=1e-9)
    # Closure at the centre ends where the null vector changes sign: bisection on the hand-built columns.
    lo, hi = 0.3, 0.5
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if has_closure(columns_4rpr(mid)) else (lo, mid)
    assert lo == pytest.approx(0.396, abs=5e-4) and has_closure(columns_4rpr(-lo + 1e-6))
    for form in ('paper', 'statics'):
        (a, b), = report.claim('4.1-extreme-orientation').values[form]['closure']
        assert a == pytest.approx(-lo, abs=1e-5) and b == pytest.approx(lo, abs=1e-5)
    # Centre of the AWS: W (lo + hi) / 2, its m_z at -0.35 (the moment is the same in both frames).
    mz = 0.5 * columns_4rpr(-0.35)[2].sum()
    assert mz == pytest.approx(0.1635, abs=5e-5)
    # Cable 1 fixed at a bound: a translate of the zonotope of the other three columns.
    for phi, share in ((0.0, 0.25), (-0.35, 0.0362), (0.35, 0.4638)):
        w = columns_4rpr(phi)
        ref = abs(np.linalg.det(w[:, 1:])) / zonotope_volume(w)
        assert ref == pytest.approx(share, abs=5e-5)
        for form in ('paper', 'statics'):
            got = report.claim('4.1-hypercubes').values[form]['fraction'][str(phi)]
            assert got == pytest.approx([ref, ref], rel=1e-7)
    for form in ('paper', 'statics'):
        v = report.claim('4.1-mz-shift').values[form]
        assert v['centroid_mz_minus'] == pytest.approx(mz, rel=1e-9) and v['centroid_mz_plus'] == pytest.approx(-mz)
    # Counts are powers of two of the actuators (extreme combinations): 2^8, 2^5 (paper) and 2^4 (statics).
    assert report.claim('4.1-256-vertices').values['paper']['images'] == 2 ** 8
    assert report.claim('4.2-16-vertices').values['paper']['images'] == 2 ** 5
    assert report.claim('4.2-16-vertices').values['statics']['images'] == 2 ** 4
    # The +-0.4 parallelepiped is no cuboid: one pair of face normals meets at about 21.5 deg.
    for form in ('paper', 'statics'):
        angles = report.claim('4.1-cuboidal').values[form]['face_normal_angles_deg']
        for phi in ('-0.4', '0.4'):
            assert len(angles[phi]) == 3 and angles[phi][0] == pytest.approx(21.54, abs=0.05)
            assert all(80.0 < a < 89.0 for a in angles[phi][1:])


def test_report_states_its_modelling_choices_and_prints_no_round_off(report):
    text = render_markdown(report)
    assert 'Case 4 (some sliders active, others locked) is assembled chain by chain' in text
    assert 'positive tensions' in text and 'rcdpr_ros/core/wrench.py' in text
    assert 'face normals meet at 21.5, 87.2, 87.3 deg' in report.claim('4.1-cuboidal').reason
    assert '32 are vertices of the polytope' in report.claim('4.1-256-vertices').reason
    # Margins of 1e-17 are round-off: printed as 0, so the committed text does not depend on the platform.
    assert 'e-17' not in text and 'e-16' not in text
    assert '(margins +0.4 / -0.4: 0 / 0)' in report.claim('4.2-asymmetry').reason


def test_committed_reproduction_report_is_what_the_command_writes(tmp_path, capsys):
    out = tmp_path / 'reproduction.md'
    assert main(['report', '--out', str(out)]) == 0
    committed = (REPO / 'docs' / 'reproduction.md').read_text()
    assert out.read_text() == committed, \
        'docs/reproduction.md is stale: rerun `rcdpr report --out docs/reproduction.md`'


def test_report_extension_matches_a_direct_sweep(report):
    row = next(r for r in report.extension if r['robot'] == 'paper_4rpr')
    robot = load_robot('paper_4rpr')
    g = workspace_grid(robot, 5, 5, (0.0, 0.3))
    req = EXTENSION_REQUIRED['paper_4rpr']
    cmp = compare_workspaces(sweep_workspace(robot, g, 'statics', req),
                             sweep_workspace(robot, g, 'statics', req, 'optimal', budget=100))
    assert row['comparison'] == cmp
    assert cmp['union_area_m2']['optimal'] >= cmp['union_area_m2']['fixed']


def test_markdown_prints_the_computed_numbers(report):
    text = render_markdown(report)
    assert text.count('\n| ') >= len(report.claims) + 1
    c = report.claim('4.1-extreme-orientation')
    lo, hi = c.values['statics']['closure'][0]
    assert f'[{lo:+.3f}, {hi:+.3f}]' in text
    assert report.claim('4.2-16-vertices').paper in text
    assert 'paper_4prpr' in text and 'figures/fig3_paper_4rpr.png' in text


def test_report_cli_writes_the_markdown(tmp_path, capsys):
    out = tmp_path / 'docs' / 'reproduction.md'
    assert main(['report', '--no-extension', '--out', str(out)]) == 0
    text = out.read_text()
    assert text.startswith('# Reproduction') and '| 4.2 |' in text and 'Beyond the paper' not in text
    assert 'claims (' in capsys.readouterr().out
