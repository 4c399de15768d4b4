"""Process launcher (rcdpr_ros.launcher), ``rcdpr sim``, the launch file and the parameter file."""
import importlib.util
import json
import os
import signal
import subprocess
import sys
import threading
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
                                parameters={'robot': 'lab_4prpr', 'rate_hz': 500.0,
                                            'slider_status': ('locked', 'active'), 'frame_id': '1'},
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


def test_process_group_restarts_an_exited_process_in_its_place():
    with launcher.ProcessGroup(sink=None) as group:
        a = group.start('a', [sys.executable, '-c', 'import time; print("up", flush=True); time.sleep(60)'])
        b = group.start('b', [sys.executable, '-c', 'import sys; sys.exit(3)'])
        assert a.wait_for_output('up', 10.0) and b.wait(10.0) == 3
        with pytest.raises(ValueError, match='still running'):
            group.restart('a', [sys.executable, '-c', 'pass'])
        with pytest.raises(ValueError, match='not in this group'):
            group.restart('c', [sys.executable, '-c', 'pass'])
        b2 = group.restart('b', [sys.executable, '-c', 'import time; print("again", flush=True); time.sleep(60)'])
        assert b2.wait_for_output('again', 10.0)
        assert group.processes == [a, b2] and group['b'] is b2 and group.replaced == [b]
        assert group.replaced[0].returncode == 3 and group.exited() == []
    assert not b2.running and b2.stop_signal == 'SIGINT'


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


# ---------------------------------------------------------------------------------------------------
# process lifecycle: a second SIGINT during the shutdown, death of the parent
# ---------------------------------------------------------------------------------------------------

CTRL_C_TWICE = '''
import signal, sys, time
from rcdpr_ros import launcher
with launcher.interrupt_once(restore=False) as interrupt:
    try:
        print('working', flush=True)
        while True:
            time.sleep(0.01)
    except KeyboardInterrupt:
        print('stopping', flush=True)
    finally:
        interrupt.disarm()
        time.sleep(0.5)          # a clean-up long enough for the second SIGINT to land in it
        print('cleaned up', flush=True)
sys.exit(0)
'''


def test_interrupt_once_raises_on_the_first_sigint_and_absorbs_the_next_ones():
    proc = launcher.ManagedProcess('ctrl-c', [sys.executable, '-c', CTRL_C_TWICE], sink=None)
    try:
        assert proc.wait_for_output('working', 10.0), proc.output()
        os.killpg(proc.pid, signal.SIGINT)
        assert proc.wait_for_output('stopping', 5.0), proc.output()
        for _ in range(3):
            os.killpg(proc.pid, signal.SIGINT)
            time.sleep(0.02)
        assert proc.wait(5.0) == 0, proc.output()
        assert proc.output().splitlines() == ['working', 'stopping', 'cleaned up']
    finally:
        proc.stop(1.0, 1.0)


def test_interrupt_once_restores_the_handlers_and_reports_the_signal():
    before = signal.getsignal(signal.SIGUSR1)
    with pytest.raises(RuntimeError):
        with launcher.interrupt_once((signal.SIGUSR1,), RuntimeError) as interrupt:
            assert interrupt.armed and not interrupt.interrupted
            os.kill(os.getpid(), signal.SIGUSR1)
            time.sleep(1.0)     # (the handler runs at the next bytecode; this line is not finished)
    assert interrupt.interrupted and not interrupt.armed
    assert signal.getsignal(signal.SIGUSR1) is before
    with launcher.interrupt_once((signal.SIGUSR1,), RuntimeError) as interrupt:
        interrupt.disarm()
        os.kill(os.getpid(), signal.SIGUSR1)   # absorbed: no exception
        time.sleep(0.01)
    assert interrupt.interrupted


def test_a_ctrl_c_while_stopping_is_absorbed_and_the_stop_completes():
    proc = launcher.ManagedProcess('stubborn', [sys.executable, '-c', STUBBORN, 'SIGINT'], sink=None)
    assert proc.wait_for_output('ready', 10.0)
    before = signal.getsignal(signal.SIGINT)
    timer = threading.Timer(0.2, os.kill, (os.getpid(), signal.SIGINT))   # Ctrl-C during the SIGINT wait
    timer.start()
    try:
        code = proc.stop(sigint_timeout=0.6, sigterm_timeout=2.0)   # no KeyboardInterrupt escapes
    finally:
        timer.join()
    assert code == -signal.SIGTERM and proc.stop_signal == 'SIGTERM'
    assert signal.getsignal(signal.SIGINT) is before


PARENT = '''
import sys, time
from rcdpr_ros import launcher
child = launcher.ManagedProcess('child', [sys.executable, '-c', 'import time; time.sleep(60)'], sink=None)
print(child.pid, flush=True)
time.sleep(60)
'''


def _gone(pid: int) -> bool:
    """The process no longer runs (no such PID, or a zombie waiting for its new parent to reap it)."""
    try:
        with open(f'/proc/{pid}/stat') as f:
            return f.read().rsplit(')', 1)[1].split()[0] in ('Z', 'X')
    except FileNotFoundError:
        return True


def _kill_if_ours(pid: int, marker: str) -> None:
    """SIGKILL ``pid`` if it still runs a command line containing ``marker`` (a leftover of this test)."""
    try:
        with open(f'/proc/{pid}/cmdline', 'rb') as f:
            if marker.encode() in f.read():
                os.kill(pid, signal.SIGKILL)
    except (FileNotFoundError, ProcessLookupError):
        pass


def test_a_started_process_dies_with_its_parent_even_on_sigkill():
    parent = launcher.ManagedProcess('parent', [sys.executable, '-c', PARENT], sink=None)
    child = None
    try:
        assert parent.wait_for_output('', 10.0) and parent.output().strip().isdigit(), parent.output()
        child = int(parent.output().strip())
        assert not _gone(child)
        parent.send_signal(signal.SIGKILL)
        assert parent.wait(5.0) == -signal.SIGKILL
        deadline = time.monotonic() + 5.0
        while not _gone(child) and time.monotonic() < deadline:
            time.sleep(0.02)
        assert _gone(child), f'child {child} outlived its parent'
    finally:
        parent.stop(1.0, 1.0)
        if child is not None:
            _kill_if_ours(child, 'time.sleep(60)')


def test_isolate_dds_exports_the_loopback_environment(monkeypatch):
    monkeypatch.setattr(os, 'environ', dict(os.environ, ROS_LOCALHOST_ONLY='1', ROS_DOMAIN_ID='0'))
    iso = launcher.isolate_dds(7, netns=False, no_netns_reason='not wanted here')
    assert (iso.netns, iso.mode, iso.reason, iso.domain_id) == (False, 'loopback', 'not wanted here', 7)
    assert iso.describe() == 'loopback profile only (not wanted here)'
    expected = launcher.localhost_env(7)
    assert {k: os.environ[k] for k in launcher.DDS_ENV_KEYS} == {k: expected[k] for k in launcher.DDS_ENV_KEYS}
    assert os.environ['ROS_DOMAIN_ID'] == '7' and 'ROS_LOCALHOST_ONLY' not in os.environ


def test_the_node_list_has_one_source():
    assert launcher.CONTROL_NODES == launcher.NODES[1:] and launcher.NODES[0] == 'sim_hardware'
    assert sorted(launcher.SLIDER_STATUS_ORDER) == sorted(launcher.NODES)
    assert launcher.SLIDER_STATUS_ORDER[:2] == ('sim_hardware', 'tension_allocator')
    from rcdpr_ros.commands import demo
    assert demo.NODES is launcher.NODES and demo.MODEL_NODES is launcher.SLIDER_STATUS_ORDER


@pytest.mark.ros
def test_nodes_end_with_exit_0_and_no_traceback_on_two_quick_sigints_to_their_group():
    """A terminal Ctrl-C on ``ros2 launch``: SIGINT to the process group, then launch's own SIGINT.

    model_node is busy with sim_hardware's joint_states when the signals come (a stop inside a
    callback is where the shutdown used to go wrong: exit -2, or a traceback from a publish on a
    context shut down under it)."""
    env = launcher.localhost_env(launcher.domain_id_for(offset=502))
    with launcher.ProcessGroup(sink=None) as group:
        for name in ('sim_hardware', 'model_node'):
            group.start(name, launcher.node_command(name, parameters={'robot': 'lab_4prpr'}), env)
        assert group['sim_hardware'].wait_for_output('simulating lab_4prpr', 30.0), group['sim_hardware'].output()
        assert group['model_node'].wait_for_output('modelling lab_4prpr', 30.0), group['model_node'].output()
        time.sleep(1.0)                          # joint_states flowing into model_node
        for _ in range(2):
            for proc in group.processes:
                os.killpg(proc.pid, signal.SIGINT)
            time.sleep(0.005)
        codes = {proc.name: proc.wait(10.0) for proc in group.processes}
        assert codes == {'sim_hardware': 0, 'model_node': 0}, [p.output() for p in group.processes]
        for proc in group.processes:
            assert 'Traceback' not in proc.output() and 'KeyboardInterrupt' not in proc.output(), proc.output()


def _started_pids(output: str) -> dict:
    """``name -> pid`` from the ``rcdpr sim: started a (pid 1), b (pid 2)`` line."""
    import re
    line = next(line for line in output.splitlines() if line.startswith('rcdpr sim: started'))
    return {name: int(pid) for name, pid in re.findall(r'(\w+) \(pid (\d+)\)', line)}


@pytest.mark.ros
def test_nodes_started_by_rcdpr_sim_die_with_it_even_on_sigkill():
    env = launcher.localhost_env(launcher.domain_id_for(offset=503))
    proc = launcher.ManagedProcess('rcdpr', [sys.executable, '-m', 'rcdpr_ros.cli', 'sim', '--nodes', 'sim_hardware',
                                             'model_node'], env, sink=None)
    pids = {}
    try:
        assert proc.wait_for_output('[model_node]', 30.0), proc.output()
        pids = _started_pids(proc.output())
        assert sorted(pids) == ['model_node', 'sim_hardware'] and not any(_gone(p) for p in pids.values())
        proc.send_signal(signal.SIGKILL)
        assert proc.wait(5.0) == -signal.SIGKILL
        deadline = time.monotonic() + 5.0
        while not all(_gone(p) for p in pids.values()) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert [n for n, p in pids.items() if not _gone(p)] == [], proc.output()
    finally:
        proc.stop(2.0, 2.0)
        for pid in pids.values():
            _kill_if_ours(pid, 'rcdpr_ros.ros.')


def test_a_child_sees_sigint_when_the_launcher_was_started_with_sigint_ignored():
    # a shell without job control starts `cmd &` with SIGINT ignored, and exec keeps an ignore: the
    # launcher's children must still get the SIGINT that starts every stop (not wait for the SIGTERM)
    script = (
        'import signal, sys\n'
        'signal.signal(signal.SIGINT, signal.SIG_IGN)\n'
        'from rcdpr_ros import launcher\n'
        'p = launcher.ManagedProcess("child", [sys.executable, "-c", sys.argv[1]], sink=None)\n'
        'assert p.wait_for_output("ready", 10.0)\n'
        'code = p.stop(sigint_timeout=5.0, sigterm_timeout=3.0)\n'
        'print(p.stop_signal, code)\n')
    out = subprocess.run([sys.executable, '-c', script, STUBBORN], capture_output=True, text=True, timeout=30,
                         cwd=os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    assert out.returncode == 0, out.stderr
    signal_name, code = out.stdout.split()
    assert signal_name == 'SIGINT' and int(code) != 0
