"""Process launcher (rcdpr_ros.launcher), ``rcdpr sim``, the launch file and the parameter file."""
import importlib.util
import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from rcdpr_ros import launcher
from rcdpr_ros.commands import sim as sim_command
from rcdpr_ros.core.robot import load_robot

ROOT = Path(__file__).resolve().parents[1]


def test_node_command_builds_ros_args():
    cmd = launcher.node_command('sim_hardware', namespace='rig1', params_files=['a.yaml'],
                                parameters={'robot': 'lab_4prpr', 'rate_hz': 500.0, 'slider_status': ('locked', 'active'),
                                            'frame_id': '1'},
                                remappings={'joint_states': 'js'}, log_level='warn')
    assert cmd[:4] == [sys.executable, '-m', 'rcdpr_ros.ros.sim_hardware', '--ros-args']
    text = ' '.join(cmd[4:])
    assert text == ("-r __ns:=/rig1 --params-file a.yaml -p robot:=lab_4prpr -p rate_hz:=500.0 "
                    "-p slider_status:=[locked, active] -p frame_id:='1' -r joint_states:=js --log-level warn")


def test_localhost_env_and_domain_ids():
    env = launcher.localhost_env(42, base={'ROS_LOCALHOST_ONLY': '1', 'KEEP': 'x'})
    assert env['ROS_DOMAIN_ID'] == '42' and env['RMW_IMPLEMENTATION'] == 'rmw_fastrtps_cpp'
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST' and 'ROS_LOCALHOST_ONLY' not in env
    profile = Path(env['FASTRTPS_DEFAULT_PROFILES_FILE'])
    assert profile == Path(env['FASTDDS_DEFAULT_PROFILES_FILE']) and profile.is_file()
    xml = profile.read_text()
    assert '<useBuiltinTransports>false</useBuiltinTransports>' in xml and '<address>127.0.0.1</address>' in xml
    assert env['KEEP'] == 'x'
    ids = {launcher.domain_id_for(pid, k) for pid in range(1000, 1100) for k in range(3)}
    assert min(ids) >= 1 and max(ids) <= 101 and len(ids) > 50
    with pytest.raises(ValueError):
        launcher.localhost_env(200)


STUBBORN = '''
import signal, sys, time
for name in sys.argv[1:]:
    signal.signal(getattr(signal, name), lambda *a: print('ignored', flush=True))
print('ready', flush=True)
while True:
    time.sleep(0.05)
'''


@pytest.mark.parametrize('ignored, expected_signal, expected_code', [
    ((), 'SIGINT', 'nonzero'),  # default SIGINT: KeyboardInterrupt traceback, exit 1
    (('SIGINT',), 'SIGTERM', -signal.SIGTERM),
    (('SIGINT', 'SIGTERM'), 'SIGKILL', -signal.SIGKILL),
])
def test_stop_escalates_sigint_sigterm_sigkill(ignored, expected_signal, expected_code):
    lines = []
    proc = launcher.ManagedProcess('stubborn', [sys.executable, '-c', STUBBORN, *ignored], sink=lines.append)
    assert proc.wait_for_output('ready', 10.0)
    t0 = time.monotonic()
    code = proc.stop(sigint_timeout=0.5, sigterm_timeout=0.5)
    assert time.monotonic() - t0 < 4.0
    assert proc.stop_signal == expected_signal
    assert (code != 0) if expected_code == 'nonzero' else code == expected_code
    assert not proc.running
    assert lines[0] == '[stubborn] ready'


def test_process_group_stops_everything_it_started():
    with launcher.ProcessGroup(sink=None) as group:
        a = group.start('a', [sys.executable, '-c', 'import time; print("up", flush=True); time.sleep(60)'])
        b = group.start('b', [sys.executable, '-c', 'print("done")'])
        assert a.wait_for_output('up', 10.0) and b.wait(10.0) == 0
        assert group.exited() == [b]
        with pytest.raises(ValueError):
            group.start('a', [sys.executable, '-c', 'pass'])
    assert not a.running and a.stop_signal == 'SIGINT'


def test_plan_skips_missing_nodes():
    start, skipped = sim_command.plan(launcher.NODES, available=lambda n: n != 'model_node')
    assert start == ['sim_hardware', 'tension_allocator', 'pose_controller'] and skipped == ['model_node']
    assert launcher.node_available('sim_hardware') and not launcher.node_available('no_such_node')


def run_rcdpr(args, timeout=60):
    return subprocess.run([sys.executable, '-m', 'rcdpr_ros.cli', *args], capture_output=True, text=True,
                          timeout=timeout, env=launcher.localhost_env(launcher.domain_id_for(offset=500)))


@pytest.mark.ros
def test_rcdpr_sim_runs_and_stops_the_suite():
    out = run_rcdpr(['sim', '--duration', '2', '--nodes', 'sim_hardware', '--json'])
    assert out.returncode == 0, out.stdout + out.stderr
    summary = json.loads(out.stdout.strip().splitlines()[-1])
    assert summary['ok'] and summary['exit_codes'] == {'sim_hardware': 0}
    assert summary['stop_signals'] == {'sim_hardware': 'SIGINT'}
    assert '[sim_hardware] ' in out.stdout and 'simulating lab_4prpr' in out.stdout


@pytest.mark.ros
def test_rcdpr_sim_stops_its_nodes_when_interrupted():
    proc = launcher.ManagedProcess('rcdpr', [sys.executable, '-m', 'rcdpr_ros.cli', 'sim', '--nodes', 'sim_hardware'],
                                   launcher.localhost_env(launcher.domain_id_for(offset=501)), sink=None)
    assert proc.wait_for_output('simulating lab_4prpr', 20.0), proc.output()
    assert proc.stop(sigint_timeout=15.0) == 0, proc.output()
    assert 'stopped (interrupted): sim_hardware exit 0 after SIGINT' in proc.output()


def test_rcdpr_sim_loads_the_parameter_files_in_the_launch_file_order():
    default = [Path(f) for f in launcher.default_params_files(None)]
    assert [(p.parent.name, p.name) for p in default] == [('config', 'control.yaml'), ('config', 'sim.yaml')]
    assert [str(p) for p in default] == launcher.default_params_files()
    mine = launcher.default_params_files(['mine.yaml', 'other.yaml'])
    assert Path(mine[0]).name == 'control.yaml' and mine[1:] == ['mine.yaml', 'other.yaml']


def test_rcdpr_sim_rejects_an_unknown_robot():
    out = run_rcdpr(['sim', '--robot', 'no_such_robot', '--duration', '1'])
    assert out.returncode == 2 and 'no_such_robot' in out.stderr


def test_launch_file_declares_the_loop_and_its_arguments():
    path = ROOT / 'launch' / 'sim.launch.py'
    spec = importlib.util.spec_from_file_location('sim_launch', path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)  # importable without launch_ros
    assert module.NODES == launcher.NODES
    assert [a[0] for a in module.ARGUMENTS] == ['robot', 'namespace', 'params_file', 'use_sim_hardware', 'enclave',
                                                'localhost']
    assert module.MANAGED == ('sim_hardware', 'tension_allocator')
    assert module.ros_arguments(' /rcdpr ') == ['--enclave', '/rcdpr'] and module.ros_arguments('') == []
    with pytest.raises(ValueError, match='absolute enclave'):
        module.ros_arguments('rcdpr')
    assert all(a[2] for a in module.ARGUMENTS)  # every argument has a description
    # a robot given on the command line wins; none given: the parameter files' robot is kept
    assert module.node_parameters('c.yaml', 'mine.yaml', 'paper_4rpr') == ['c.yaml', 'mine.yaml',
                                                                          {'robot': 'paper_4rpr'}]
    assert module.node_parameters('c.yaml', 'mine.yaml', '') == ['c.yaml', 'mine.yaml']
    if not module.HAVE_LAUNCH_ROS:
        with pytest.raises(RuntimeError, match='rcdpr sim'):
            module.generate_launch_description()
    else:  # pragma: no cover - in a ROS 2 install
        assert len(module.generate_launch_description().entities) == len(module.ARGUMENTS) + 1


def test_sim_yaml_only_sets_declared_sim_hardware_parameters():
    from rcdpr_ros.ros.sim_hardware import parameter_specs
    data = yaml.safe_load((ROOT / 'config' / 'sim.yaml').read_text())
    assert data['/**']['ros__parameters']['robot'] == 'lab_4prpr'
    declared = {s.name: s for s in parameter_specs(load_robot('lab_4prpr'))}
    for name, value in data['/**/sim_hardware']['ros__parameters'].items():
        assert name in declared, name
        assert declared[name].check(value) is None, (name, value)
        if declared[name].type == 'double':
            assert isinstance(value, float), f'{name}: write doubles with a decimal point'
