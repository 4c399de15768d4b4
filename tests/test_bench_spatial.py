"""``benchmarks/bench_spatial.py --quick`` runs and its accuracy figures hold (speed is not asserted)."""
import json
import subprocess
import sys
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[1] / 'benchmarks' / 'bench_spatial.py'

pytestmark = pytest.mark.timeout(240)


def test_bench_spatial_quick_is_exact():
    out = subprocess.run([sys.executable, str(BENCH), '--quick', '--json'], capture_output=True, text=True,
                         timeout=200)
    assert out.returncode == 0, out.stderr[-2000:]
    data = json.loads(out.stdout)
    margin = data['margin']
    assert margin['max_abs_error_vs_reference'] < 1e-9
    assert margin['batched_rate_poses_per_s'] > 0 and margin['single']['samples'] == 50
    home = data['numbers']['poses']['home']
    assert home['feasible_zero_wrench'] and home['capacity_margin_zero_wrench'] > 0
    assert len(set(home['lengths_m'])) == 1  # the symmetric home pose
    for case in data['allocation']:
        for path in ('fast', 'full'):
            row = case[path]
            assert row['optimal'] == row['solves'] and row['bound_violations'] == 0, (case['robot'], path)
            assert row['wrench_residual_max'] < 1e-6 and row['equality_residual_max'] < 1e-9
    assert {c['shape'] for c in data['allocation']} == {'6 x 8', '6 x 16'}
