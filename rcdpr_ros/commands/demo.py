"""``rcdpr demo``: the simulated closed loop end to end, with goals, a reconfiguration and a slider lock.

Starts ``sim_hardware``, ``model_node``, ``tension_allocator`` and ``pose_controller`` as separate
processes (loopback-only DDS; inside a private network namespace when run as root, so nothing reaches
a real network; the rig first, and the others only once it is active and in its safe hold), then an
in-process conductor node sends goal poses in turn: a translation, a second
one, an orientation outside the wrench-closure interval of the home sliders (``pose_controller``
re-plans the sliders), a goal with two sliders locked at run time (``slider_status`` set on every
node), a fault drill (``tension_allocator`` killed with SIGKILL: the rig holds the platform still in its
position hold, then the allocator is started again and takes over), and a return home with the sliders
active again. For each goal it waits until the ground-truth
pose error stays below the tolerance for the hold time (or the per-goal timeout), shows a live status
line on stderr, then prints a summary table, checks every recorded actuator command against the
robot's limits, writes a plot of the run (``out/demo.png`` by default) and stops every process it
started (SIGINT, then SIGTERM, then SIGKILL, by PID).

Exit code 0 when every goal was reached, the rig held through the fault (drift <= 2 mm and 5 mrad, speed
<= 2 cm/s)
and the restarted allocator commanded again, no command was out of bounds and every node stopped
cleanly; 1 otherwise; 2 for invalid arguments.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from .. import launcher
from ..core.errors import ConfigError
from ..core.robot import Robot, load_robot, resolve_robot_path
from ..core.spatial import is_spatial
from .output_paths import check_output_file

#: Node start order (hardware first).
NODES = launcher.NODES
#: Nodes whose slider_status changes together (hardware first, so its brakes act first).
MODEL_NODES = launcher.SLIDER_STATUS_ORDER
START_TIMEOUT_S = 40.0
#: Plot labels of the pose channels (planar, spatial).
POSE_LABELS = ('x (m)', 'y (m)', 'phi (rad)')
POSE_LABELS6 = ('x (m)', 'y (m)', 'z (m)', 'rx (rad)', 'ry (rad)', 'rz (rad)')


@dataclass(frozen=True)
class Step:
    """One step of the demo: a goal pose, or a slider-status change before the next goal."""

    label: str
    pose: tuple = ()
    status: tuple = ()
    note: str = ''
    #: a node to kill (SIGKILL) and start again, the rig holding meanwhile
    fault: str = ''

    @property
    def is_goal(self) -> bool:
        """True when this step sends a goal pose."""
        return bool(self.pose)


def spatial_demo_steps(robot) -> list:
    """The demo sequence of a spatial robot; poses ``(x, y, z, rx, ry, rz)`` tuned on ``spatial_8prpr`` (the
    4 m x 3 m x 2 m IPAnema frame), placed relative to other frame boxes.

    A translation towards a corner, a goal in that corner that the home sliders cannot hold (the pose
    controller re-plans the sliders), a translation with roll, pitch and yaw back near the centre, a goal
    with every other slider locked, the fault drill and the return home.
    """
    c, h = robot.frame_center, robot.frame_half

    def at(fx: float, fy: float, fz: float, *rot: float) -> tuple:
        return tuple(float(v) for v in (c[0] + fx * h[0], c[1] + fy * h[1], c[2] + fz * h[2])) + rot

    k = robot.n_sliders
    lock = tuple('locked' if j % 2 == 0 else 'active' for j in range(k))
    steps = [Step('translate', at(0.4, 0.4, 0.1, 0.0, 0.0, 0.0), note='home sliders'),
             Step('reconfigure', at(0.8, 0.733, 0.0, 0.0, 0.0, 0.0), note='infeasible with the home sliders'),
             Step('translate+rotate', at(0.15, 0.133, 0.0, 0.08, -0.05, 0.06), note='roll, pitch, yaw')]
    if k:
        locked = ', '.join(n for n, st in zip(robot.slider_names, lock) if st == 'locked')
        steps += [Step('lock', status=lock), Step('locked goal', at(0.1, 0.067, 0.1, 0.0, 0.0, 0.0),
                                                  note=f'{locked} locked'),
                  Step('unlock', status=tuple(robot.slider_status))]
    steps.append(Step('fault', fault='tension_allocator', note='allocator killed (SIGKILL), the rig holds, restart'))
    steps.append(Step('home', at(0.0, 0.0, 0.0, 0.0, 0.0, 0.0), note='sliders active again, after the restart'))
    return steps


def demo_steps(robot: Robot) -> list:
    """The demo sequence; poses tuned on ``lab_4prpr`` (2 m frame), scaled to other frames (a spatial
    robot: :func:`spatial_demo_steps`)."""
    if is_spatial(robot):
        return spatial_demo_steps(robot)
    sx, sy = float(robot.frame_half[0]), float(robot.frame_half[1])
    k = robot.n_sliders
    lock = tuple('locked' if j % 2 == 0 else 'active' for j in range(k))
    steps = [
        Step('translate', (0.3 * sx, 0.2 * sy, 0.0), note='home sliders'),
        Step('translate+rotate', (-0.3 * sx, -0.15 * sy, 0.1), note='small slider move'),
        Step('reconfigure', (0.0, 0.0, 0.4), note='phi outside the home closure interval'),
    ]
    if k:
        steps.append(Step('lock', status=lock))
        locked = ', '.join(n for n, s in zip(robot.slider_names, lock) if s == 'locked')
        steps.append(Step('locked goal', (0.15 * sx, 0.1 * sy, 0.3), note=f'{locked} locked'))
        steps.append(Step('unlock', status=tuple(robot.slider_status)))
    steps.append(Step('fault', fault='tension_allocator', note='allocator killed (SIGKILL), the rig holds, restart'))
    steps.append(Step('home', (0.0, 0.0, 0.0), note='sliders active again, after the restart'))
    return steps


def _json_fields(result: Any) -> dict:
    """A result's fields for JSON: tuples as lists, non-finite floats as ``None``."""
    def value(v: Any) -> Any:
        if isinstance(v, tuple):
            return list(v)
        return None if isinstance(v, float) and not math.isfinite(v) else v
    return {k: value(v) for k, v in result.__dict__.items()}


@dataclass
class GoalResult:
    """Outcome of one goal."""

    index: int
    label: str
    goal: tuple
    reached: bool = False
    rejected: str = ''
    seconds: float = float('nan')
    position_error: float = float('nan')
    angle_error: float = float('nan')
    max_tension: float = float('nan')
    min_tension: float = float('nan')
    slider_travel: float = 0.0
    locked_travel: float = 0.0
    infeasible: int = 0
    min_margin: float = float('nan')
    note: str = ''
    slider_status: tuple = ()

    def as_dict(self) -> dict:
        """The fields as a dict for JSON (tuples as lists, non-finite floats as ``None``)."""
        return _json_fields(self)


#: before the kill the loop settles (pose steady within 0.2 mm / 0.5 mrad over 0.5 s, at most this long, s)
FAULT_SETTLE_TIMEOUT_S = 5.0
#: the rig must hold the platform's origin within this of where it was at the fault (m) ...
FAULT_DRIFT_LIMIT = 0.002
#: ... and its orientation within this (rad) ...
FAULT_ROTATION_LIMIT = 0.005
#: ... never moving faster than this (m/s) ...
FAULT_SPEED_LIMIT = 0.02
#: ... for this long with no node commanding it (s; the rig's 0.5 s watchdog, then its position hold) ...
FAULT_HOLD_S = 3.0
#: ... and the restarted node must command again within this (s; process start, DDS discovery, activation).
FAULT_RECOVERY_TIMEOUT_S = 30.0


@dataclass
class FaultResult:
    """Outcome of a fault drill: a node killed, the rig holding, the node started again.

    Drift and speed are of the ground-truth platform pose, from the kill to the first command of the
    restarted node; ``drift`` is the largest distance of the platform's origin from where it was at the
    kill (m), ``rotation`` the largest orientation change (rad), ``peak_speed`` the largest speed of the
    origin between two consecutive pose samples (m/s).
    """

    label: str
    node: str
    exit_code: int | None = None
    settle_seconds: float = float('nan')
    hold_seconds: float = float('nan')
    drift: float = float('nan')
    rotation: float = float('nan')
    peak_speed: float = float('nan')
    commands_while_down: int = 0
    recovery_seconds: float = float('nan')
    outage_seconds: float = float('nan')
    failure: str = ''

    @property
    def held(self) -> bool:
        """The platform stayed still while no node commanded the rig."""
        return (math.isfinite(self.drift) and self.drift <= FAULT_DRIFT_LIMIT and self.rotation <= FAULT_ROTATION_LIMIT
                and self.peak_speed <= FAULT_SPEED_LIMIT and self.commands_while_down == 0)

    @property
    def ok(self) -> bool:
        """Held, and the restarted node commanded again."""
        return self.held and math.isfinite(self.recovery_seconds) and not self.failure

    def as_dict(self) -> dict:
        """The fields and verdicts as a dict for JSON (non-finite floats as ``None``)."""
        return _json_fields(self) | {'held': self.held, 'ok': self.ok}

    def describe(self) -> str:
        """One line for people."""
        if self.failure:
            return f'fault drill ({self.node}): FAILED: {self.failure}'
        return (f'fault drill: {self.node} killed (SIGKILL, exit {self.exit_code}); the rig held '
                f'{self.hold_seconds:.1f} s without commands: drift {1e3 * self.drift:.3f} mm, '
                f'{1e3 * self.rotation:.3f} mrad, peak speed {1e3 * self.peak_speed:.2f} mm/s '
                f'({"held" if self.held else "DID NOT HOLD"}); restarted, commanding again after '
                f'{self.recovery_seconds:.1f} s ({self.outage_seconds:.1f} s after the kill)')


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``demo`` subcommand and its options."""
    parser = subparsers.add_parser('demo', help='run the closed loop end to end: goals, reconfiguration, lock',
                                   description=__doc__.split('\n\n')[1].replace('\n', ' '))
    parser.add_argument('--robot', default='lab_4prpr',
                        help='robot name or YAML path (default: lab_4prpr; goals are tuned for it)')
    parser.add_argument('--out', default='out/demo.png', metavar='PNG', help='plot of the run (default: out/demo.png)')
    parser.add_argument('--goal-timeout', type=float, default=20.0, metavar='S', help='per-goal timeout (s)')
    parser.add_argument('--position-tolerance', type=float, default=0.005, metavar='M',
                        help='position error that counts as reached (m, default 0.005)')
    parser.add_argument('--angle-tolerance', type=float, default=0.01, metavar='RAD',
                        help='orientation error that counts as reached (rad, default 0.01)')
    parser.add_argument('--hold', type=float, default=0.5, metavar='S',
                        help='time the error must stay within tolerance (s, default 0.5)')
    parser.add_argument('--domain-id', type=int, metavar='N', help='ROS_DOMAIN_ID (default: derived from the PID)')
    parser.add_argument('--no-netns', dest='netns', action='store_false',
                        help='do not enter a private network namespace (loopback profile only)')
    parser.add_argument('--verbose', action='store_true', help='forward the nodes\' output')
    parser.add_argument('--json', action='store_true', help='print the summary as one JSON object')
    parser.set_defaults(func=run)


# ---------------------------------------------------------------------------------------------------
# live status
# ---------------------------------------------------------------------------------------------------

class StatusLine:
    """One status line on stderr: rewritten in place on a terminal, one line per second otherwise."""

    def __init__(self, stream=sys.stderr):
        self.stream = stream
        self.tty = bool(getattr(stream, 'isatty', lambda: False)())
        self._last = -math.inf
        self._width = 0

    def show(self, text: str) -> None:
        """Show ``text``: rewritten in place at most every 0.1 s on a terminal, else one line a second."""
        now = time.monotonic()
        if self.tty:
            if now - self._last < 0.1:
                return
            pad = max(0, self._width - len(text))
            self.stream.write('\r' + text + ' ' * pad)
            self._width = len(text)
        else:
            if now - self._last < 1.0:
                return
            self.stream.write(text + '\n')
        self._last = now
        self.stream.flush()

    def done(self, text: str = '') -> None:
        """End the status line: clear it on a terminal, then write ``text`` (if any) on its own line."""
        if self.tty and self._width:
            self.stream.write('\r' + ' ' * self._width + '\r')
        if text:
            self.stream.write(text + '\n')
        self.stream.flush()
        self._width = 0
        self._last = -math.inf


# ---------------------------------------------------------------------------------------------------
# run
# ---------------------------------------------------------------------------------------------------

def _errors(goal: Sequence[float], pose: np.ndarray) -> tuple:
    """(position error (m), orientation error (rad)) of ``pose`` to ``goal``: planar, or on SE(3) (6-vectors)."""
    if len(goal) == 6:
        from ..core.spatial_pose_control import se3_error
        e = se3_error(goal, pose)
        return float(np.linalg.norm(e[:3])), float(np.linalg.norm(e[3:]))
    from ..core.pose_control import pose_error
    e = pose_error(goal, pose)
    return float(math.hypot(e[0], e[1])), float(abs(e[2]))


def _allocator_total(conductor, key: str, before: float | None = None) -> int:
    items = conductor.since('allocator', -math.inf)
    if before is not None:
        items = [i for i in items if i[0] <= before]
    if not items:
        return 0
    try:
        return int(float(items[-1][1].get(key, 0)))
    except ValueError:
        return 0


def _goal_feedback(conductor, t0: float) -> tuple:
    """(accepted message, rejected reason) of the pose controller since ``t0``, from the ``state``
    KeyValue of its ``pose_controller: goal`` status (the message is for people)."""
    for t, d in reversed(conductor.since('controller', t0)):
        state = d.get('state', '')
        if state == 'rejected':
            return '', d.get('message', '')
        if state == 'accepted':
            return d.get('message', ''), ''
    return '', ''


def _run_goal(conductor, step: Step, index: int, total: int, args, status: StatusLine, robot: Robot,
              slider_status: tuple) -> GoalResult:
    res = GoalResult(index=index, label=step.label, goal=tuple(float(v) for v in step.pose), note=step.note,
                     slider_status=slider_status)
    infeasible_before = _allocator_total(conductor, 'total_infeasible')
    start_sliders = conductor.latest('sliders')
    t0 = time.monotonic()
    conductor.send_goal(step.pose)
    inside_since = None
    pos_e = ang_e = float('nan')
    while True:
        time.sleep(0.02)
        now = time.monotonic()
        latest = conductor.latest('poses')
        if latest is not None:
            pos_e, ang_e = _errors(step.pose, latest[1])
        ok = pos_e <= args.position_tolerance and ang_e <= args.angle_tolerance
        if ok:
            inside_since = inside_since if inside_since is not None else now
            if now - inside_since >= args.hold:
                res.reached = True
                res.seconds = inside_since - t0
                break
        else:
            inside_since = None
        _, rejected = _goal_feedback(conductor, t0)
        if rejected:
            res.rejected = rejected
            break
        if now - t0 > args.goal_timeout:
            break
        tens = conductor.latest('tensions')
        margin = conductor.latest('margins')
        tens_text = f'T {np.min(tens[1]):5.1f}-{np.max(tens[1]):5.1f} N' if tens else 'T ?'
        margin_text = f'margin {margin[1]:6.2f}' if margin else 'margin ?'
        status.show(f'goal {index}/{total} {step.label:<16s} err {1e3 * pos_e:7.1f} mm {1e3 * ang_e:7.1f} mrad | '
                    f'{tens_text} | {margin_text} | {now - t0:5.1f} s')
    t1 = time.monotonic()
    res.position_error, res.angle_error = pos_e, ang_e
    tensions = [v for _, v in conductor.since('tensions', t0)]
    if tensions:
        arr = np.array(tensions)
        res.max_tension, res.min_tension = float(arr.max()), float(arr.min())
    sliders = [v for _, v in conductor.since('sliders', t0)]
    if sliders and start_sliders is not None:
        travel = np.max(np.abs(np.array(sliders) - start_sliders[1]), axis=0)
        res.slider_travel = float(travel.max())
        locked = [j for j, s in enumerate(slider_status) if s == 'locked']
        res.locked_travel = float(travel[locked].max()) if locked else 0.0
    margins = [v for _, v in conductor.since('margins', t0)]
    if margins:
        res.min_margin = float(np.min(margins))
    # diagnostics are aggregated at 2 Hz: wait for the period that covers the end of the goal
    conductor.wait_for(lambda: any(t >= t1 for t, _ in conductor.since('allocator', t1)), 1.5)
    res.infeasible = max(0, _allocator_total(conductor, 'total_infeasible') - infeasible_before)
    verdict = 'reached' if res.reached else ('REJECTED' if res.rejected else 'NOT reached')
    status.done(f'goal {index}/{total} {step.label}: {verdict} '
                + (f'in {res.seconds:.2f} s' if res.reached else f'({res.rejected or "timeout"})')
                + f', error {1e3 * pos_e:.2f} mm / {1e3 * ang_e:.2f} mrad')
    return res


def _platform_motion(poses: list, origin: np.ndarray) -> tuple:
    """(largest drift (m), largest rotation (rad), peak speed (m/s)) of ``poses`` ((t, (3,)) samples)
    from ``origin``; NaNs when there are fewer than two samples."""
    if len(poses) < 2:
        return float('nan'), float('nan'), float('nan')
    t = np.array([p[0] for p in poses])
    q = np.array([p[1] for p in poses])
    if q.shape[1] == 6:       # a spatial pose: 3D drift, rotation angle from the origin's orientation
        errors = np.array([_errors(origin, pose) for pose in q])
        drift, rotation = float(np.max(errors[:, 0])), float(np.max(errors[:, 1]))
        step = np.linalg.norm(np.diff(q[:, :3], axis=0), axis=1)
    else:
        drift = float(np.max(np.hypot(q[:, 0] - origin[0], q[:, 1] - origin[1])))
        rotation = float(np.max(np.abs(np.angle(np.exp(1j * (q[:, 2] - origin[2]))))))
        step = np.hypot(np.diff(q[:, 0]), np.diff(q[:, 1]))
    dt = np.diff(t)
    keep = dt > 1e-4                                   # samples delivered in one burst carry no speed
    speed = float(np.max(step[keep] / dt[keep])) if np.any(keep) else float('nan')
    return drift, rotation, speed


def _run_fault(conductor, step: Step, group, start, status: StatusLine) -> FaultResult:
    """Kill ``step.fault`` with SIGKILL, watch the rig hold for :data:`FAULT_HOLD_S`, start the node
    again and wait for its first command."""
    import signal

    res = FaultResult(label=step.label, node=step.fault)

    def settled() -> bool:
        now = time.monotonic()
        window = conductor.since('poses', now - 0.5)
        if len(window) < 10 or now - window[0][0] < 0.45:
            return False
        drift, rotation, _ = _platform_motion(window, np.asarray(window[0][1], dtype=float))
        return drift < 2e-4 and rotation < 5e-4

    t0 = time.monotonic()
    conductor.wait_for(settled, FAULT_SETTLE_TIMEOUT_S, 0.05)
    res.settle_seconds = time.monotonic() - t0
    latest = conductor.latest('poses')
    if latest is None:
        res.failure = 'no platform pose before the fault'
        return res
    proc = group[step.fault]
    t_kill = time.monotonic()
    origin = np.asarray(latest[1], dtype=float)
    proc.send_signal(signal.SIGKILL)
    res.exit_code = proc.wait(5.0)
    if res.exit_code is None:
        res.failure = f'{step.fault} (pid {proc.pid}) did not die on SIGKILL within 5 s'
        return res
    while time.monotonic() - t_kill < FAULT_HOLD_S:
        time.sleep(0.05)
        drift, _, _ = _platform_motion(conductor.since('poses', t_kill), origin)
        status.show(f'fault: {step.fault} killed, rig holding: drift {1e3 * drift:6.3f} mm | '
                    f'{time.monotonic() - t_kill:4.1f} s')
    t_restart = time.monotonic()
    res.hold_seconds = t_restart - t_kill
    # commands stamped after the kill can only come from a second writer (the killed one is gone)
    res.commands_while_down = len(conductor.since('commands', t_kill + 0.05))
    start(step.fault, restart=True)

    def commanding() -> bool:
        return bool(conductor.since('commands', t_restart))

    if conductor.wait_for(lambda: commanding() or not group[step.fault].running, FAULT_RECOVERY_TIMEOUT_S, 0.05) \
            and commanding():
        t_back = conductor.since('commands', t_restart)[0][0]
        res.recovery_seconds, res.outage_seconds = t_back - t_restart, t_back - t_kill
    else:
        res.failure = (f'{step.fault} exited {group[step.fault].returncode} after the restart'
                       if not group[step.fault].running
                       else f'{step.fault} did not command within {FAULT_RECOVERY_TIMEOUT_S:g} s of its restart')
        t_back = time.monotonic()
    res.drift, res.rotation, res.peak_speed = _platform_motion(
        [p for p in conductor.since('poses', t_kill) if p[0] <= t_back], origin)
    status.done(res.describe())
    return res


def _steady(conductor, window: float = 1.0, rate: float = 50.0) -> bool:
    """The loop runs: the goal subscriber is matched and commands and poses flowed for ``window`` s."""
    if conductor.goal_pub.get_subscription_count() == 0:
        return False
    now = time.monotonic()
    recent = conductor.since('commands', now - window)
    poses = conductor.since('poses', now - window)
    first = conductor.since('commands', -math.inf)[:1]
    return bool(first) and now - first[0][0] >= window and len(recent) >= rate * window and \
        len(poses) >= rate * window


def _set_status(conductor, status: tuple, robot: Robot, printer) -> str:
    """Set ``slider_status`` on every node (hardware first); returns '' or the first failure."""
    for node in MODEL_NODES:
        result = conductor.set_parameters(node, {'slider_status': list(status)})[0]
        if not result.successful:
            return f'{node} refused slider_status {list(status)}: {result.reason}'
    expected = robot.with_slider_status(list(status)).actuator_names

    def switched() -> bool:
        latest = conductor.latest('commands')
        return latest is not None and tuple(latest[1]) == expected

    if not conductor.wait_for(switched, 3.0):
        return f'tension_allocator did not switch to the command order {list(expected)}'
    printer(f'slider_status -> {list(status)}: command order {list(expected)}')
    return ''


def _check_invalid_parameter(conductor) -> str:
    """An invalid update must be refused with a reason; returns the reason (or a failure text)."""
    bad = ['flying'] + ['active'] * (conductor.robot.n_sliders - 1)
    result = conductor.set_parameters('tension_allocator', {'slider_status': bad})[0]
    return f'refused as expected: {result.reason}' if not result.successful and result.reason else \
        f'UNEXPECTED: accepted ({result.reason})'


def _format_table(results: list, violations: int, commands: int) -> str:
    third = 'z' if results and len(results[0].goal) == 6 else 'phi'
    head = (f'{"#":>2} {"goal":<16} {"x":>6} {"y":>6} {third:>6} {"result":<9} {"time s":>6} {"pos mm":>7} '
            f'{"ang mrad":>8} {"T max N":>7} {"slider mm":>9} {"lock mm":>7} {"infeas":>6} {"margin":>6}')
    lines = [head, '-' * len(head)]
    for r in results:
        verdict = 'reached' if r.reached else ('rejected' if r.rejected else 'TIMEOUT')
        lines.append(f'{r.index:>2} {r.label:<16} {r.goal[0]:>6.3f} {r.goal[1]:>6.3f} {r.goal[2]:>6.3f} {verdict:<9} '
                     f'{r.seconds:>6.2f} {1e3 * r.position_error:>7.2f} {1e3 * r.angle_error:>8.2f} '
                     f'{r.max_tension:>7.1f} {1e3 * r.slider_travel:>9.1f} {1e3 * r.locked_travel:>7.2f} '
                     f'{r.infeasible:>6d} {r.min_margin:>6.2f}')
    lines.append('-' * len(head))
    lines.append(f'actuator commands recorded: {commands}, out of bounds or non-finite: {violations}')
    return '\n'.join(lines)


def _plot_channels(ax, samples: list, prefix: str, t_origin: float) -> None:
    """One line per channel of ``samples`` ((t, (n,)) records), labelled ``<prefix>1..n``."""
    if not samples:
        return
    t = np.array([p[0] for p in samples]) - t_origin
    v = np.array([p[1] for p in samples])
    for i in range(v.shape[1]):
        ax.plot(t, v[:, i], lw=1, label=f'{prefix}{i + 1}')
    ax.legend(loc='upper left', bbox_to_anchor=(1.005, 1.0), fontsize=8)


def _plot(rec, results: list, events: list, path: Path, t_origin: float) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(4, 1, figsize=(10, 11), sharex=True)
    if rec.poses:
        t = np.array([p[0] for p in rec.poses]) - t_origin
        q = np.array([p[1] for p in rec.poses])
        names = POSE_LABELS6 if q.shape[1] == 6 else POSE_LABELS
        for i, name in enumerate(names):
            axes[0].plot(t, q[:, i], color=f'C{i}', label=name)
    goals = [(t, g) for t, kind, g in events if kind == 'goal']
    t_end = (rec.poses[-1][0] if rec.poses else t_origin) - t_origin
    for k, (t_goal, goal) in enumerate(goals):
        t_next = goals[k + 1][0] - t_origin if k + 1 < len(goals) else t_end
        for i in range(len(goal)):
            axes[0].hlines(goal[i], t_goal - t_origin, t_next, colors=f'C{i}', linestyles='dashed', lw=0.9)
    locked_from = None
    for t, kind, status in events:
        if kind != 'status':
            continue
        if 'locked' in status and locked_from is None:
            locked_from = t - t_origin
        elif 'locked' not in status and locked_from is not None:
            for ax in axes:
                ax.axvspan(locked_from, t - t_origin, color='0.92', zorder=0)
            locked_from = None
    if locked_from is not None:
        for ax in axes:
            ax.axvspan(locked_from, t_end, color='0.92', zorder=0)
    for ax in axes:
        for t_goal, _ in goals:
            ax.axvline(t_goal - t_origin, color='0.8', lw=0.8, zorder=0)
        for t_fault, kind, t_back in events:
            if kind == 'fault':
                ax.axvspan(t_fault - t_origin, t_back - t_origin, color='#f4cccc', zorder=0)
    axes[0].set_ylabel('pose (dashed: goals)')
    axes[0].set_title('grey band: sliders locked; red band: allocator killed, rig holding, until it commands again',
                      fontsize=8, loc='left')
    axes[0].legend(loc='upper left', bbox_to_anchor=(1.005, 1.0), fontsize=8)
    _plot_channels(axes[1], rec.tensions, 'cable', t_origin)
    axes[1].set_ylabel('tension (N)')
    _plot_channels(axes[2], rec.sliders, 'slider', t_origin)
    axes[2].set_ylabel('slider (m)')
    if rec.margins:
        t = np.array([p[0] for p in rec.margins]) - t_origin
        v = np.array([p[1] for p in rec.margins])
        axes[3].plot(t, np.where(np.isfinite(v), v, np.nan), color='C3')
    axes[3].axhline(0.0, color='k', lw=0.8)
    axes[3].set_ylabel('capacity margin')
    axes[3].set_xlabel('time (s)')
    reached = sum(r.reached for r in results)
    fig.suptitle(f'rcdpr demo: {reached}/{len(results)} goals reached')
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90, bbox_inches='tight')
    plt.close(fig)


@dataclass
class DemoRun:
    """What a run of the demo produced (times are ``time.monotonic()`` seconds)."""

    results: list = field(default_factory=list)       # GoalResult per goal
    faults: list = field(default_factory=list)        # FaultResult per fault drill
    events: list = field(default_factory=list)        # (t, 'goal' | 'status' | 'fault', payload)
    failure: str = ''
    t_origin: float = 0.0
    rec: object = None                                # the conductor's Recording


def _check_args(args: argparse.Namespace) -> Robot:
    """Refuse bad options before anything starts (ConfigError naming the option); returns the robot."""
    resolve_robot_path(args.robot)
    check_output_file(args.out)
    for name in ('goal_timeout', 'position_tolerance', 'angle_tolerance', 'hold'):
        v = getattr(args, name)
        if not (math.isfinite(v) and v > 0):
            raise ConfigError(f'--{name.replace("_", "-")}: must be > 0, got {v}')
    if args.domain_id is not None and not 0 <= args.domain_id <= launcher.MAX_DOMAIN_ID:
        raise ConfigError(f'--domain-id: must be in 0..{launcher.MAX_DOMAIN_ID}, got {args.domain_id}')
    return load_robot(args.robot)


def _run_steps(conductor, steps: list, group, start, args, robot: Robot, status: StatusLine, say,
               run: DemoRun) -> None:
    """Run the demo steps in order (goals, slider-status changes, fault drills) into ``run``."""
    current_status = tuple(robot.slider_status)
    n_goals = sum(s.is_goal for s in steps)
    k = 0
    for step in steps:
        if group.exited():
            run.failure = '; '.join(f'{p.name} exited with code {p.returncode}' for p in group.exited())
            return
        if step.fault:
            t_fault = time.monotonic()
            fault = _run_fault(conductor, step, group, start, status)
            run.faults.append(fault)
            outage = fault.outage_seconds if math.isfinite(fault.outage_seconds) else time.monotonic() - t_fault
            run.events.append((t_fault, 'fault', t_fault + outage))
            if fault.failure:
                run.failure = fault.describe()
                return
            continue
        if not step.is_goal:
            run.failure = _set_status(conductor, step.status, robot, say)
            if run.failure:
                return
            current_status = step.status
            run.events.append((time.monotonic(), 'status', step.status))
            continue
        k += 1
        run.events.append((time.monotonic(), 'goal', step.pose))
        run.results.append(_run_goal(conductor, step, k, n_goals, args, status, robot, current_status))


def _run_suite(args, robot: Robot, group, env: dict, domain: int, status: StatusLine, say) -> DemoRun:
    """Bring the suite up (the rig first, in its hold), run the steps, stop every process."""
    run = DemoRun(t_origin=time.monotonic())
    conductor = None
    params_files = launcher.default_params_files()
    try:
        from ..ros.lifecycle import bring_up_first

        parameters = {'robot': args.robot}
        own_parameters: dict = {}
        if is_spatial(robot):       # the package files carry planar gains and pretension: a spatial robot's own
            from ..core.spatial_pose_control import SPATIAL_ALLOCATOR, SPATIAL_GAINS
            own_parameters = {'pose_controller': {k: list(v) for k, v in SPATIAL_GAINS.items()},
                              'tension_allocator': dict(SPATIAL_ALLOCATOR)}

        def start(name: str, restart: bool = False):
            own = own_parameters.get(name, {})
            cmd = launcher.node_command(name, params_files=params_files, parameters={**parameters, **own})
            return group.restart(name, cmd, env) if restart else group.start(name, cmd, env)

        # the rig first, active and in its safe hold; only then the nodes that can command it
        rig_s = bring_up_first(start, NODES, START_TIMEOUT_S)
        say('started ' + ', '.join(f'{p.name} (pid {p.pid})' for p in group.processes)
            + (f'; sim_hardware active (safe hold) {rig_s:.1f} s before the control nodes started'
               if rig_s is not None else ''))
        from ..ros.conductor import Conductor
        conductor = Conductor(robot, domain)
        ready = rig_s is not None and \
            conductor.wait_for(lambda: _steady(conductor) or bool(group.exited()), START_TIMEOUT_S, 0.1)
        if rig_s is None:
            run.failure = f'the suite did not start: sim_hardware not active within {START_TIMEOUT_S:g} s'
        elif not ready or group.exited():
            exited = '; '.join(f'{p.name} exited {p.returncode}' for p in group.exited())
            run.failure = 'the suite did not start: ' + (exited or f'no actuator commands within {START_TIMEOUT_S:g} s')
        else:
            say(f'suite up in {time.monotonic() - run.t_origin:.1f} s; invalid parameter update: '
                f'{_check_invalid_parameter(conductor)}')
            run.t_origin = time.monotonic()
            _run_steps(conductor, demo_steps(robot), group, start, args, robot, status, say, run)
    except KeyboardInterrupt:
        run.failure = 'interrupted'
        status.done()
    finally:
        run.rec = conductor.snapshot() if conductor is not None else None
        if conductor is not None:
            conductor.close()
    return run


def run(args: argparse.Namespace) -> int:
    """Entry point of ``rcdpr demo``: check the options, run the closed-loop demo, report and plot it."""
    robot = _check_args(args)
    out = sys.stdout if not args.json else sys.stderr

    def say(text: str) -> None:
        print(text, file=out, flush=True)

    iso = launcher.isolate_dds(args.domain_id, netns=args.netns, no_netns_reason='disabled by --no-netns')
    env = launcher.localhost_env(iso.domain_id)
    say(f'rcdpr demo: {robot.name}, DDS domain {iso.domain_id}, {iso.describe()}')
    sink = (lambda line: print(line, file=sys.stderr, flush=True)) if args.verbose else None
    group = launcher.ProcessGroup(sink=sink)
    try:
        demo = _run_suite(args, robot, group, env, iso.domain_id, StatusLine(), say)
    finally:
        codes = group.stop_all(5.0, 3.0)
    return _report(args, robot, iso, group, codes, demo, say)


def _report(args, robot: Robot, iso, group, codes: dict, demo: DemoRun, say) -> int:
    """Plot, print the table (or the JSON object) and the verdict; returns the exit code."""
    n_goals = sum(s.is_goal for s in demo_steps(robot))
    rec, results = demo.rec, demo.results
    signals = {p.name: p.stop_signal for p in group.processes}
    unclean = {n: c for n, c in codes.items() if c != 0}
    violations = len(rec.violations) if rec is not None else 0
    n_commands = len(rec.commands) if rec is not None else 0
    plot_path = Path(args.out)
    plotted = False
    if rec is not None and rec.poses:
        try:
            _plot(rec, results, demo.events, plot_path, demo.t_origin)
            plotted = True
        except Exception as exc:  # noqa: BLE001 - the run's verdict does not depend on the plot
            say(f'plot failed: {exc}')
    reached = sum(r.reached for r in results)
    ok = (not demo.failure and reached == n_goals and len(results) == n_goals and violations == 0 and not unclean
          and all(f.ok for f in demo.faults))
    if args.json:
        print(json.dumps({'robot': robot.name, 'isolation': iso.mode, 'domain_id': iso.domain_id,
                          'goals': [r.as_dict() for r in results], 'reached': reached, 'goal_count': n_goals,
                          'faults': [f.as_dict() for f in demo.faults],
                          'commands': n_commands, 'commands_out_of_bounds': violations,
                          'violations': [v for _, v in (rec.violations if rec else [])][:20],
                          'plot': str(plot_path) if plotted else None, 'exit_codes': codes,
                          'stop_signals': signals, 'failure': demo.failure, 'ok': ok}))
    else:
        print(_format_table(results, violations, n_commands), flush=True)
        for f in demo.faults:
            print(f.describe(), flush=True)
        if rec is not None and rec.violations:
            for _, v in rec.violations[:5]:
                print(f'  out of bounds: {v}')
        print('nodes stopped: ' + ', '.join(f'{n} exit {c}' + (f' ({signals[n]})' if signals[n] else '')
                                            for n, c in codes.items()), flush=True)
        if plotted:
            print(f'plot: {plot_path}', flush=True)
        print(f'rcdpr demo: {reached}/{n_goals} goals reached' + (f'; {demo.failure}' if demo.failure else '')
              + ('' if ok else ' -> FAILED'), flush=True)
    if not ok and not args.verbose:
        for p in group.processes:
            if p.returncode != 0 or demo.failure:
                tail = '\n'.join(p.output().splitlines()[-15:])
                print(f'--- last output of {p.name} ---\n{tail}', file=sys.stderr)
    return 0 if ok else 1
