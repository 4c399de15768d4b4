"""`rcdpr demo` end to end: the suite as processes, five goals (one reconfiguration, one with sliders
locked at run time), a fault drill (the allocator killed and restarted, the rig holding), every command
in bounds, a plot, and every process stopped cleanly."""
import json
import subprocess
import sys

import pytest

pytestmark = [pytest.mark.ros, pytest.mark.timeout(240)]


def test_demo_reaches_every_goal_and_stops_its_processes(tmp_path):
    png = tmp_path / 'demo.png'
    proc = subprocess.run([sys.executable, '-m', 'rcdpr_ros.cli', 'demo', '--json', '--out', str(png)],
                          capture_output=True, text=True, timeout=200)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    assert result['ok'] and result['failure'] == ''
    assert result['reached'] == result['goal_count'] == 5
    assert result['commands'] > 500 and result['commands_out_of_bounds'] == 0
    goals = {g['label']: g for g in result['goals']}
    assert goals['reconfigure']['slider_travel'] > 0.1          # the sliders moved for it (m)
    assert goals['locked goal']['locked_travel'] < 1e-9        # the locked sliders did not
    assert all(g['position_error'] < 0.005 and g['angle_error'] < 0.01 for g in result['goals'])
    # the fault drill: the allocator killed, the rig held the platform still, the restart took over
    [fault] = result['faults']
    assert fault['node'] == 'tension_allocator' and fault['exit_code'] == -9 and fault['ok'], fault
    assert fault['hold_seconds'] >= 3.0 and fault['commands_while_down'] == 0
    assert fault['drift'] < 0.002 and fault['rotation'] < 0.005 and fault['peak_speed'] < 0.02
    assert 0 < fault['recovery_seconds'] < 30 and goals['home']['reached']
    assert set(result['exit_codes'].values()) == {0}
    assert set(result['stop_signals'].values()) == {'SIGINT'}
    assert png.stat().st_size > 10_000 and png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    assert 'goal 5/5' in proc.stderr                            # the live status line
