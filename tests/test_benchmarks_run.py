"""The core benchmarks run on a short budget and their accuracy figures hold.

Speed is not asserted here (that is what the benchmarks print); what is asserted could fail on a
broken core: the batched capacity margin equals the hull-based one, the allocator's answers meet the
equality rows and the bounds, the workspace section reports all three reference robots with the
optimal-slider margin at least the home one and the fast planner's plans equal to the reference's.
"""
import json
import subprocess
import sys
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[1] / 'benchmarks'

pytestmark = pytest.mark.timeout(240)


def run_json(script: str, *args: str) -> dict:
    out = subprocess.run([sys.executable, str(BENCH / script), '--json', *args], capture_output=True, text=True,
                         timeout=200)
    assert out.returncode == 0, out.stderr[-2000:]
    return json.loads(out.stdout)


def test_bench_aws_quick_is_exact_and_includes_the_workspace_section():
    data = run_json('bench_aws.py', '--quick', '--poses', '20000', '--repeats', '1')
    cases = {r['case'] for r in data['rows']}
    assert {'random-m4', 'random-m5', 'random-m8', 'paper_4prpr-statics', 'paper_4prpr-paper'} <= cases
    assert {r['method'] for r in data['rows']} >= {'batched', 'single', 'hull'}
    assert data['summary']['max_abs_error_vs_hull'] < 1e-9
    assert all(r['poses_per_s'] > 0 for r in data['rows'])
    robots = data['workspace']['robots']
    assert set(robots) == {'paper_4rpr', 'paper_4prpr', 'lab_4prpr'}
    for name, r in robots.items():
        assert r['sweep_fixed']['rate_evaluated_per_s'] > 0 and r['sweep_optimal']['rate_evaluated_per_s'] > 0
        planner = r['planner']['default']
        assert planner['mean_margin'] >= planner['mean_margin_home'], name
        # the default (fast) planner gives the reference implementation's plans and maps
        for label in ('default', 'fast'):
            assert r['planner'][label]['max_abs_margin_diff_vs_reference'] <= 1e-12, (name, label)
            assert r['planner'][label]['poses_below_reference'] == 0, (name, label)
        assert r['sweep_optimal']['max_abs_diff_vs_reference'] <= 1e-12, name


def test_bench_allocation_short_run_is_exact_and_inside_the_bounds():
    data = run_json('bench_allocation.py', '--iterations', '250', '--baseline-iterations', '30', '--passes', '1')
    names = {c['case'] for c in data['cases']}
    assert any('6 x 12' in n for n in names) and len(names) >= 7
    for case in data['cases']:
        for path in ('fast', 'full'):
            row = case[path]
            assert row['equality_residual_max'] <= 1e-9, (case['case'], path)
            assert row['bound_violations'] == 0, (case['case'], path)
            assert row['optimal'] == row['solves'], (case['case'], path)
