#!/usr/bin/env python3
"""Benchmark of the control nodes over real DDS (loopback only): latency and drops at high rates.

In one run, with the nodes as separate processes and an in-process probe:

* ``echo``       the baseline: a plain rclpy node (``--echo-node`` mode of this script) republishes every
  ``WrenchStamped`` it receives; the probe sends 1 kHz and times the round trip;
* ``allocator``  ``tension_allocator`` fed with ``joint_states`` of a still rig (100 Hz) and
  ``wrench_command`` at 1 kHz: latency from sending a wrench to receiving its ``actuator_commands``.
  The commands are correlated by the wrench they produce: command ``k`` asks for
  ``f_x = 2 N + (k mod 1000) * 0.01 N``, and the probe recovers ``k`` from ``J x`` of the received
  command (``J`` of the known configuration; the allocator is exact to 1e-9 N);
* ``model_node`` fed with ``joint_states`` at 500 Hz: how many samples it turned into a pose estimate
  (published / dropped, from the probe's count and the node's own counters: received, published,
  skipped by its ``max_rate_hz`` flood guard) and the latency from sending a sample to receiving its
  estimate (matched by stamp).

Reports p50 / p99 / max (ms), the ratio of each p99 to the echo's p99 and of each node's CPU share
(user + system time of its process over the loaded phase, 1.0 = one core) to the echo's. Goals:
allocator p99 <= 2 ms and no dropped command at 1 kHz; allocator CPU <= 1.2x and p99 <= 1.1x the
echo's of the same run (issue 13, item 6). The echo receives one message and publishes one per
request; the allocator receives one and publishes two (``actuator_commands`` and ``achieved_wrench``).
Bounded (about 30 s); DDS stays on 127.0.0.1 (private network namespace when run as root, else the
loopback profile). ``--json`` prints one JSON object.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import threading
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _common as C  # noqa: E402

GOAL_P99_MS = 2.0
GOAL_CPU_OVER_ECHO = 1.2
GOAL_P99_OVER_ECHO = 1.1
W0 = np.array([2.0, -1.0, 0.05])
STEP_N = 0.01
RESIDUES = 1000


# ---------------------------------------------------------------------------------------------------
# echo node (baseline), run as a separate process
# ---------------------------------------------------------------------------------------------------

def echo_node() -> int:
    """``main`` of the baseline node: republish every ``echo_in`` WrenchStamped on ``echo_out``."""
    from geometry_msgs.msg import WrenchStamped
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from rcdpr_ros.ros.node_main import run_node

    class Echo(Node):
        def __init__(self):
            super().__init__('bench_echo')
            qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)
            pub = self.create_publisher(WrenchStamped, 'echo_out', qos)
            self.create_subscription(WrenchStamped, 'echo_in', pub.publish, qos)

    return run_node(Echo, [])


# ---------------------------------------------------------------------------------------------------
# load generation and measurement (the probe is rcdpr_ros.ros.background_node.BackgroundNode)
# ---------------------------------------------------------------------------------------------------

def paced(rate: float, seconds: float, send) -> int:
    """Call ``send(k)`` at ``rate`` Hz for ``seconds`` (absolute deadlines; late calls catch up)."""
    period = 1.0 / rate
    n = int(round(rate * seconds))
    t0 = time.perf_counter()
    for k in range(n):
        target = t0 + k * period
        while True:
            delay = target - time.perf_counter()
            if delay <= 0:
                break
            time.sleep(delay if delay > 2e-4 else 0)
        send(k)
    return n


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of a process (s), from /proc (Linux)."""
    with open(f'/proc/{pid}/stat') as f:
        fields = f.read().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def stats(latencies_s: list) -> dict:
    """p50 / p99 / max of latencies (s) in ms (``_common.percentiles``); NaNs when nothing came back."""
    if not latencies_s:
        return {'p50': math.nan, 'p99': math.nan, 'max': math.nan}
    return C.percentiles(latencies_s, unit='ms')


def stamp_ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


# ---------------------------------------------------------------------------------------------------
# phases
# ---------------------------------------------------------------------------------------------------

def bench_echo(probe, rate: float, seconds: float, meter) -> dict:
    from geometry_msgs.msg import WrenchStamped
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    deep = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    sent, lat, lock = {}, [], threading.Lock()

    def on_echo(msg):
        t = time.perf_counter()
        k = msg.header.stamp.nanosec
        with lock:
            if k in sent:
                lat.append(t - sent.pop(k))

    probe.node.create_subscription(WrenchStamped, 'echo_out', on_echo, deep)
    reliable1 = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)
    pub = probe.node.create_publisher(WrenchStamped, 'echo_in', reliable1)
    assert probe.wait_for(lambda: pub.get_subscription_count() > 0, 20.0), 'echo node did not appear'
    time.sleep(0.5)

    def send(k):
        msg = WrenchStamped()
        msg.header.stamp.sec, msg.header.stamp.nanosec = 1, k
        with lock:
            sent[k] = time.perf_counter()
        pub.publish(msg)

    meter.start()
    n = paced(rate, seconds, send)
    meter.stop()
    time.sleep(0.3)
    return {'rate_hz': rate, 'sent': n, 'received': len(lat), 'dropped': n - len(lat), **stats(lat)}


def bench_allocator(probe, robot, rate: float, seconds: float, meter) -> dict:
    from geometry_msgs.msg import WrenchStamped
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from rcdpr_ros.core.kinematics import cable_lengths
    from rcdpr_ros.core.wrench import wrench_jacobian
    from rcdpr_ros.ros import conversions, qos

    pose, sliders = np.zeros(3), robot.home_sliders()
    J = wrench_jacobian(robot, pose, sliders, 'statics', 'world').matrix
    lengths = cable_lengths(robot, pose, sliders)
    positions = np.r_[sliders, lengths]
    deep = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    lock = threading.Lock()
    sent_at = np.full(RESIDUES, np.nan)
    by_value = []
    decode_errors = [0]
    received = [0]

    def on_command(msg):
        t = time.perf_counter()
        x = np.asarray(msg.data, dtype=float)
        if x.shape[0] != J.shape[1]:
            return
        fx = float(J[0] @ x)
        r = (fx - W0[0]) / STEP_N
        k = int(round(r))
        with lock:
            received[0] += 1
            if abs(r - k) > 0.05 or not 0 <= k < RESIDUES:
                decode_errors[0] += 1
                return
            t_sent = sent_at[k]
            if not math.isnan(t_sent):
                by_value.append(t - t_sent)
                sent_at[k] = np.nan

    probe.node.create_subscription(Float64MultiArray, 'actuator_commands', on_command, deep)
    joints = probe.node.create_publisher(JointState, 'joint_states', qos.sensor_data())
    wrench = probe.node.create_publisher(WrenchStamped, 'wrench_command', qos.commands())
    stop = threading.Event()

    def feed_joints():
        while not stop.is_set():
            joints.publish(conversions.joint_state_from_arrays(robot.joint_names, positions, np.zeros(len(positions)),
                                                               stamp=probe.node.get_clock().now().to_msg()))
            time.sleep(0.01)

    feeder = threading.Thread(target=feed_joints, daemon=True)
    feeder.start()
    try:
        assert probe.wait_for(lambda: wrench.get_subscription_count() > 0, 20.0), 'tension_allocator did not appear'
        warm = conversions.wrench_to_msg(W0, 'world')
        for _ in range(200):            # warm-up: DAQP workspace, caches
            wrench.publish(warm)
            time.sleep(0.002)
        time.sleep(0.3)
        with lock:
            by_value.clear()
            received[0] = 0

        def send(k):
            w = W0 + np.array([STEP_N * (k % RESIDUES), 0.0, 0.0])
            stamp = conversions.stamp_from_seconds(1000.0 + k * 1e-3)
            msg = conversions.wrench_to_msg(w, 'world', stamp=stamp)
            with lock:
                sent_at[k % RESIDUES] = time.perf_counter()
            wrench.publish(msg)

        meter.start()
        n = paced(rate, seconds, send)
        meter.stop()
        time.sleep(0.3)
    finally:
        stop.set()
        feeder.join(timeout=1.0)
    with lock:
        return {'rate_hz': rate, 'sent': n, 'received': received[0], 'dropped': n - len(by_value),
                'decode_errors': decode_errors[0], **stats(by_value)}


def bench_model(probe, robot, rate: float, seconds: float, meter) -> dict:
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PoseStamped
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState

    from rcdpr_ros.core.kinematics import cable_lengths
    from rcdpr_ros.ros import conversions, qos

    sliders = robot.home_sliders()
    poses = [np.array([0.1 * math.sin(0.01 * k), 0.05 * math.cos(0.01 * k), 0.02 * math.sin(0.02 * k)])
             for k in range(500)]
    samples = [np.r_[sliders, cable_lengths(robot, p, sliders)] for p in poses]
    deep_be = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT)
    lock = threading.Lock()
    sent_at = {}
    lat = []
    diag = {}

    def on_estimate(msg):
        t = time.perf_counter()
        with lock:
            t_sent = sent_at.pop(stamp_ns(msg.header.stamp), None)
        if t_sent is not None:
            lat.append(t - t_sent)

    def on_diag(msg):
        for st in msg.status:
            if st.name == 'model_node: estimate':
                with lock:
                    diag.update({kv.key: kv.value for kv in st.values})

    probe.node.create_subscription(PoseStamped, 'platform_pose_estimate', on_estimate, deep_be)
    probe.node.create_subscription(DiagnosticArray, '/diagnostics', on_diag, qos.diagnostics())
    joints = probe.node.create_publisher(JointState, 'joint_states', qos.sensor_data())
    assert probe.wait_for(lambda: joints.get_subscription_count() > 0, 20.0), 'model_node did not appear'
    assert probe.wait_for(lambda: 'received' in diag, 5.0), 'no model_node diagnostics'
    with lock:
        base = int(diag.get('received', 0)), int(diag.get('published', 0)), int(diag.get('skipped', 0))

    def send(k):
        stamp = conversions.stamp_from_seconds(2000.0 + k * 1e-4)
        msg = conversions.joint_state_from_arrays(robot.joint_names, samples[k % len(samples)],
                                                  np.zeros(len(samples[0])), stamp=stamp)
        with lock:
            sent_at[stamp_ns(stamp)] = time.perf_counter()
        joints.publish(msg)

    meter.start()
    n = paced(rate, seconds, send)
    meter.stop()
    time.sleep(1.5)   # (the node's diagnostics come once a second)
    with lock:
        node_received = int(diag.get('received', 0)) - base[0]
        node_published = int(diag.get('published', 0)) - base[1]
        node_skipped = int(diag.get('skipped', 0)) - base[2]
        return {'rate_hz': rate, 'sent': n, 'received': len(lat), 'dropped': n - len(lat),
                'node_received': node_received, 'node_published': node_published, 'node_skipped': node_skipped,
                **stats(lat)}


# ---------------------------------------------------------------------------------------------------
# main
# ---------------------------------------------------------------------------------------------------

class CpuMeter:
    """CPU share of one process between :meth:`start` and :meth:`stop` (1.0 = one core)."""

    def __init__(self, pid: int):
        self.pid = pid
        self.share = math.nan

    def start(self) -> None:
        self._c0, self._t0 = cpu_seconds(self.pid), time.monotonic()

    def stop(self) -> None:
        self.share = (cpu_seconds(self.pid) - self._c0) / max(time.monotonic() - self._t0, 1e-9)


def run(seconds: float, command_depth: int | None = None) -> dict:
    from rcdpr_ros import launcher
    from rcdpr_ros.core.robot import load_robot
    from rcdpr_ros.ros.background_node import BackgroundNode
    iso = launcher.isolate_dds(launcher.domain_id_for(offset=17))
    domain = iso.domain_id
    env = launcher.localhost_env(domain)
    robot = load_robot('lab_4prpr')
    group = launcher.ProcessGroup(sink=None)
    probe = None
    result = {'isolation': 'netns' if iso.netns else f'loopback ({iso.reason})', 'robot': robot.name,
              'seconds': seconds, 'command_depth': command_depth or 1}
    extra = {} if command_depth is None else {'qos_overrides./wrench_command.subscription.depth': command_depth}
    meter = None
    t0 = time.monotonic()
    try:
        probe = BackgroundNode('bench_probe', domain)
        # one node under test at a time (the others would compete for the same cores)
        for key, proc, cmd, bench in (
                ('echo', 'echo', [sys.executable, os.path.abspath(__file__), '--echo-node'],
                 lambda: bench_echo(probe, 1000.0, seconds, meter)),
                ('allocator', 'tension_allocator', launcher.node_command('tension_allocator', parameters={
                    'robot': robot.name, 'diagnostics_period_s': 1.0, **extra}),
                 lambda: bench_allocator(probe, robot, 1000.0, seconds, meter)),
                ('model_node', 'model_node', launcher.node_command('model_node', parameters={
                    'robot': robot.name, 'diagnostics_period_s': 1.0}),
                 lambda: bench_model(probe, robot, 500.0, seconds, meter))):
            p = group.start(proc, cmd, env)
            meter = CpuMeter(p.pid)
            result[key] = bench()
            result[key]['node_cpu_share'] = meter.share
            p.stop(3.0, 2.0)
    finally:
        if probe is not None:
            probe.close()
        codes = group.stop_all(3.0, 2.0)
        if any(c != 0 for c in codes.values()):
            for p in group.processes:
                if p.returncode != 0:
                    print(f'--- {p.name} exited {p.returncode}\n{p.output()[-2000:]}', file=sys.stderr)
    base, base_cpu = result['echo']['p99'], result['echo']['node_cpu_share']
    for key in ('allocator', 'model_node'):
        result[key]['p99_over_echo_p99'] = result[key]['p99'] / base if base > 0 else math.nan
        result[key]['cpu_over_echo_cpu'] = result[key]['node_cpu_share'] / base_cpu if base_cpu > 0 else math.nan
    a = result['allocator']
    result['goal'] = {'allocator_p99_ms': GOAL_P99_MS, 'met': bool(a['p99'] <= GOAL_P99_MS and a['dropped'] == 0)}
    result['goals'] = [
        {'name': 'allocator CPU / echo CPU', 'value': a['cpu_over_echo_cpu'], 'goal': GOAL_CPU_OVER_ECHO,
         'met': bool(a['cpu_over_echo_cpu'] <= GOAL_CPU_OVER_ECHO)},
        {'name': 'allocator p99 / echo p99', 'value': a['p99_over_echo_p99'], 'goal': GOAL_P99_OVER_ECHO,
         'met': bool(a['p99_over_echo_p99'] <= GOAL_P99_OVER_ECHO)}]
    result['exit_codes'] = codes
    result['load_average'] = os.getloadavg()[0]
    result['wall_s'] = round(time.monotonic() - t0, 1)
    return result


def table(r: dict) -> str:
    rows = [('echo round trip (plain rclpy)', r['echo']),
            ('allocator wrench -> actuator_commands', r['allocator']),
            ('model_node joint_states -> estimate', r['model_node'])]
    head = (f'{"measurement":<40} {"Hz":>5} {"sent":>6} {"recv":>6} {"drop":>5} {"p50 ms":>7} {"p99 ms":>7} '
            f'{"max ms":>7}')
    lines = [head, '-' * len(head)]
    for name, d in rows:
        dropped = d.get('dropped', d['sent'] - d['received'])
        lines.append(f'{name:<40} {d["rate_hz"]:>5.0f} {d["sent"]:>6d} {d["received"]:>6d} {dropped:>5d} '
                     f'{d["p50"]:>7.3f} {d["p99"]:>7.3f} {d["max"]:>7.3f}')
    m = r['model_node']
    lines.append(f'model_node counters: received {m["node_received"]}, published {m["node_published"]}, skipped '
                 f'(max_rate_hz) {m["node_skipped"]} of {m["sent"]} sent')
    lines.append(f'p99 / echo p99: allocator {r["allocator"]["p99_over_echo_p99"]:.2f}, '
                 f'model_node {m["p99_over_echo_p99"]:.2f}; CPU of the node process while loaded: '
                 f'echo {r["echo"]["node_cpu_share"]:.0%}, allocator '
                 f'{r["allocator"]["node_cpu_share"]:.0%} ({r["allocator"]["cpu_over_echo_cpu"]:.2f}x the echo), '
                 f'model_node {m["node_cpu_share"]:.0%} ({m["cpu_over_echo_cpu"]:.2f}x)')
    for goal in r['goals']:
        lines.append(f'goal: {goal["name"]} <= {goal["goal"]:g}: {goal["value"]:.2f} '
                     f'{"met" if goal["met"] else "NOT met"}')
    g = r['goal']
    lines.append(f'goal: allocator p99 <= {g["allocator_p99_ms"]:g} ms and no drop at 1 kHz: '
                 f'{"met" if g["met"] else "NOT met"} ({r["isolation"]}, wrench_command depth '
                 f'{r["command_depth"]}, load average {r["load_average"]:.2f}, {r["wall_s"]} s)')
    return '\n'.join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--seconds', type=float, default=5.0, help='duration of each phase (s, default 5)')
    parser.add_argument('--json', action='store_true', help='print one JSON object')
    parser.add_argument('--command-depth', type=int, metavar='N',
                        help='override the allocator\'s wrench_command subscription depth (QoS override; the '
                             'contract is keep-last-1, where a burst of commands keeps only the newest)')
    parser.add_argument('--echo-node', action='store_true', help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.echo_node:
        return echo_node()
    if not 0.5 <= args.seconds <= 10.0:
        parser.error('--seconds must be in [0.5, 10]')
    if args.command_depth is not None and not 1 <= args.command_depth <= 1000:
        parser.error('--command-depth must be in [1, 1000]')
    r = run(args.seconds, args.command_depth)
    print(json.dumps(r) if args.json else table(r))
    return 0


if __name__ == '__main__':
    sys.exit(main())
