"""``rcdpr demo``: the simulated closed loop end to end, with goals, a reconfiguration and a slider lock.

Starts ``sim_hardware``, ``model_node``, ``tension_allocator`` and ``pose_controller`` as separate
processes (loopback-only DDS; inside a private network namespace when run as root, so nothing reaches
a real network; the rig first, and the others only once it is active and in its safe hold), then an
in-process conductor node sends goal poses in turn: a translation, a second
one, an orientation outside the wrench-closure interval of the home sliders (``pose_controller``
re-plans the sliders), a goal with two sliders locked at run time (``slider_status`` set on every
node), and a return home with the sliders active again. For each goal it waits until the ground-truth
pose error stays below the tolerance for the hold time (or the per-goal timeout), shows a live status
line on stderr, then prints a summary table, checks every recorded actuator command against the
robot's limits, writes a plot of the run (``out/demo.png`` by default) and stops every process it
started (SIGINT, then SIGTERM, then SIGKILL, by PID).

Exit code 0 when every goal was reached, no command was out of bounds and every node stopped
cleanly; 1 otherwise; 2 for invalid arguments.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from .. import launcher
from ..core.errors import ConfigError
from ..core.robot import Robot, load_robot, resolve_robot_path
from ..core.spatial import refuse_spatial
from .output_paths import check_output_file

#: Node start order (hardware first).
NODES = launcher.NODES
#: Nodes whose slider_status changes together (hardware first, so its brakes act first).
MODEL_NODES = launcher.SLIDER_STATUS_ORDER
START_TIMEOUT_S = 40.0


@dataclass(frozen=True)
class Step:
    """One step of the demo: a goal pose, or a slider-status change before the next goal."""

    label: str
    pose: tuple = ()
    status: tuple = ()
    note: str = ''

    @property
    def is_goal(self) -> bool:
        """True when this step sends a goal pose."""
        return bool(self.pose)


def demo_steps(robot: Robot) -> list:
    """The demo sequence; poses tuned on ``lab_4prpr`` (2 m frame), scaled to other frames."""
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
    steps.append(Step('home', (0.0, 0.0, 0.0), note='sliders active again'))
    return steps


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
        def num(v):
            return None if isinstance(v, float) and not math.isfinite(v) else v
        return {k: num(v) if not isinstance(v, tuple) else list(v) for k, v in self.__dict__.items()}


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
    head = (f'{"#":>2} {"goal":<16} {"x":>6} {"y":>6} {"phi":>6} {"result":<9} {"time s":>6} {"pos mm":>7} '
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


def _plot(rec, results: list, events: list, path: Path, t_origin: float) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(4, 1, figsize=(10, 11), sharex=True)
    if rec.poses:
        t = np.array([p[0] for p in rec.poses]) - t_origin
        q = np.array([p[1] for p in rec.poses])
        for i, (name, color) in enumerate((('x (m)', 'C0'), ('y (m)', 'C1'), ('phi (rad)', 'C2'))):
            axes[0].plot(t, q[:, i], color=color, label=name)
    goals = [(t, g) for t, kind, g in events if kind == 'goal']
    t_end = (rec.poses[-1][0] if rec.poses else t_origin) - t_origin
    for k, (t_goal, goal) in enumerate(goals):
        t_next = goals[k + 1][0] - t_origin if k + 1 < len(goals) else t_end
        for i, color in enumerate(('C0', 'C1', 'C2')):
            axes[0].hlines(goal[i], t_goal - t_origin, t_next, colors=color, linestyles='dashed', lw=0.9)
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
    axes[0].set_ylabel('pose (dashed: goals)')
    axes[0].set_title('grey band: sliders locked', fontsize=8, loc='left')
    axes[0].legend(loc='upper left', bbox_to_anchor=(1.005, 1.0), fontsize=8)
    if rec.tensions:
        t = np.array([p[0] for p in rec.tensions]) - t_origin
        v = np.array([p[1] for p in rec.tensions])
        for i in range(v.shape[1]):
            axes[1].plot(t, v[:, i], lw=1, label=f'cable{i + 1}')
        axes[1].legend(loc='upper left', bbox_to_anchor=(1.005, 1.0), fontsize=8)
    axes[1].set_ylabel('tension (N)')
    if rec.sliders:
        t = np.array([p[0] for p in rec.sliders]) - t_origin
        v = np.array([p[1] for p in rec.sliders])
        for i in range(v.shape[1]):
            axes[2].plot(t, v[:, i], lw=1, label=f'slider{i + 1}')
        axes[2].legend(loc='upper left', bbox_to_anchor=(1.005, 1.0), fontsize=8)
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


def run(args: argparse.Namespace) -> int:
    """Entry point of ``rcdpr demo``: check the options, run the closed-loop demo, report and plot it."""
    resolve_robot_path(args.robot)
    check_output_file(args.out)
    for name in ('goal_timeout', 'position_tolerance', 'angle_tolerance', 'hold'):
        v = getattr(args, name)
        if not (math.isfinite(v) and v > 0):
            raise ConfigError(f'--{name.replace("_", "-")}: must be > 0, got {v}')
    if args.domain_id is not None and not 0 <= args.domain_id <= launcher.MAX_DOMAIN_ID:
        raise ConfigError(f'--domain-id: must be in 0..{launcher.MAX_DOMAIN_ID}, got {args.domain_id}')
    robot = load_robot(args.robot)
    refuse_spatial(robot, 'rcdpr demo')
    out = sys.stdout if not args.json else sys.stderr

    def say(text: str) -> None:
        print(text, file=out, flush=True)

    iso = launcher.isolate_dds(args.domain_id, netns=args.netns, no_netns_reason='disabled by --no-netns')
    domain, isolated = iso.domain_id, iso.netns
    env = launcher.localhost_env(domain)
    say(f'rcdpr demo: {robot.name}, DDS domain {domain}, {iso.describe()}')

    sink = (lambda line: print(line, file=sys.stderr, flush=True)) if args.verbose else None
    group = launcher.ProcessGroup(sink=sink)
    conductor = None
    status = StatusLine()
    results: list = []
    events: list = []
    failure = ''
    t_origin = time.monotonic()
    steps = demo_steps(robot)
    n_goals = sum(s.is_goal for s in steps)
    params_files = launcher.default_params_files()
    try:
        from ..ros.lifecycle import bring_up_first

        def start(name: str):
            cmd = launcher.node_command(name, params_files=params_files, parameters={'robot': args.robot})
            return group.start(name, cmd, env)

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
            failure = f'the suite did not start: sim_hardware not active within {START_TIMEOUT_S:g} s'
        elif not ready or group.exited():
            exited = '; '.join(f'{p.name} exited {p.returncode}' for p in group.exited())
            failure = 'the suite did not start: ' + (exited or f'no actuator commands within {START_TIMEOUT_S:g} s')
        else:
            say(f'suite up in {time.monotonic() - t_origin:.1f} s; invalid parameter update: '
                f'{_check_invalid_parameter(conductor)}')
            t_origin = time.monotonic()
            current_status = tuple(robot.slider_status)
            k = 0
            for step in steps:
                if group.exited():
                    failure = '; '.join(f'{p.name} exited with code {p.returncode}' for p in group.exited())
                    break
                if not step.is_goal:
                    failure = _set_status(conductor, step.status, robot, say)
                    if failure:
                        break
                    current_status = step.status
                    events.append((time.monotonic(), 'status', step.status))
                    continue
                k += 1
                events.append((time.monotonic(), 'goal', step.pose))
                results.append(_run_goal(conductor, step, k, n_goals, args, status, robot, current_status))
    except KeyboardInterrupt:
        failure = 'interrupted'
        status.done()
    finally:
        rec = conductor.snapshot() if conductor is not None else None
        if conductor is not None:
            conductor.close()
        codes = group.stop_all(5.0, 3.0)
    signals = {p.name: p.stop_signal for p in group.processes}
    unclean = {n: c for n, c in codes.items() if c != 0}
    violations = len(rec.violations) if rec is not None else 0
    n_commands = len(rec.commands) if rec is not None else 0
    plot_path = Path(args.out)
    plotted = False
    if rec is not None and rec.poses:
        try:
            _plot(rec, results, events, plot_path, t_origin)
            plotted = True
        except Exception as exc:  # noqa: BLE001 - the run's verdict does not depend on the plot
            say(f'plot failed: {exc}')
    reached = sum(r.reached for r in results)
    ok = not failure and reached == n_goals and len(results) == n_goals and violations == 0 and not unclean
    if args.json:
        print(json.dumps({'robot': robot.name, 'isolation': 'netns' if isolated else 'loopback', 'domain_id': domain,
                          'goals': [r.as_dict() for r in results], 'reached': reached, 'goal_count': n_goals,
                          'commands': n_commands, 'commands_out_of_bounds': violations,
                          'violations': [v for _, v in (rec.violations if rec else [])][:20],
                          'plot': str(plot_path) if plotted else None, 'exit_codes': codes,
                          'stop_signals': signals, 'failure': failure, 'ok': ok}))
    else:
        print(_format_table(results, violations, n_commands), flush=True)
        if rec is not None and rec.violations:
            for _, v in rec.violations[:5]:
                print(f'  out of bounds: {v}')
        print('nodes stopped: ' + ', '.join(f'{n} exit {c}' + (f' ({signals[n]})' if signals[n] else '')
                                            for n, c in codes.items()), flush=True)
        if plotted:
            print(f'plot: {plot_path}', flush=True)
        print(f'rcdpr demo: {reached}/{n_goals} goals reached' + (f'; {failure}' if failure else '')
              + ('' if ok else ' -> FAILED'), flush=True)
    if not ok and not args.verbose:
        for p in group.processes:
            if p.returncode != 0 or failure:
                tail = '\n'.join(p.output().splitlines()[-15:])
                print(f'--- last output of {p.name} ---\n{tail}', file=sys.stderr)
    return 0 if ok else 1
