"""``rcdpr sim``: run the simulated node suite as separate processes (a ``ros2 launch`` stand-in).

Starts ``sim_hardware``, ``model_node``, ``tension_allocator`` and ``pose_controller`` (or the ones
named with ``--nodes``; a node whose module is not installed is skipped with a message) with the
parameter files ``config/control.yaml`` then ``config/sim.yaml`` (or ``--params-file``) and
``robot:=ROBOT`` when ``--robot`` is given (as ``launch/sim.launch.py`` does; ``--nodes model_node
tension_allocator pose_controller`` is its ``use_sim_hardware:=false``), prefixes and forwards their output, and
stops them with SIGINT, then SIGTERM, then SIGKILL on Ctrl-C (or SIGTERM), at the end of ``--duration``,
or when a node exits on its own. Further Ctrl-Cs while the nodes stop are absorbed (the stop is bounded
by ``--stop-timeout``). The nodes run in their own sessions, so a terminal Ctrl-C reaches them only
through ``rcdpr sim``; on Linux each carries a parent-death signal, so they die with ``rcdpr sim`` even
when it is killed with SIGKILL.
``sim_hardware`` is started first and the other nodes only once it is active (in its safe hold), so
nothing can command the rig before it holds.

By default DDS traffic stays on 127.0.0.1 (``--localhost``): the nodes get the Fast DDS profile
``config/dds/fastdds_localhost.xml``. To watch them from another shell, export the same
``FASTRTPS_DEFAULT_PROFILES_FILE`` and ``ROS_DOMAIN_ID`` there.

Exit code 0 when every node ran until asked to stop and exited cleanly, 1 when a node exited on its own
or failed to stop cleanly, 2 for invalid arguments.
"""
from __future__ import annotations

import argparse
import json
import signal
import sys
import time
from typing import Callable, Sequence

from .. import launcher
from ..core.errors import ConfigError
from ..core.robot import load_robot

DEFAULT_PARAMS, CONTROL_PARAMS = launcher.PARAMS_FILES[1], launcher.PARAMS_FILES[0]


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``sim`` subcommand and its options."""
    parser = subparsers.add_parser(
        'sim', help='run the simulated closed loop (sim_hardware + model, allocator, controller nodes)',
        description=__doc__.split('\n\n')[1].replace('\n', ' '))
    parser.add_argument('--robot', default=None,
                        help='robot name or YAML path; default: the robot of the parameter files (lab_4prpr in '
                             'the package config/sim.yaml), so a --params-file naming your rig is not overridden')
    parser.add_argument('--namespace', default='', help='ROS namespace of every node (default: none)')
    parser.add_argument('--duration', type=float, metavar='S',
                        help='stop after S seconds (default: run until Ctrl-C)')
    parser.add_argument('--nodes', nargs='+', choices=launcher.NODES, default=list(launcher.NODES),
                        metavar='NODE', help=f'nodes to start, in this order (default: {" ".join(launcher.NODES)})')
    parser.add_argument('--params-file', action='append', metavar='YAML',
                        help=f'parameter file (repeatable; default: the package {DEFAULT_PARAMS}); '
                             f'loaded after the package {CONTROL_PARAMS}')
    loc = parser.add_mutually_exclusive_group()
    loc.add_argument('--localhost', dest='localhost', action='store_true', default=True,
                     help='keep DDS on 127.0.0.1 with the loopback profile (default)')
    loc.add_argument('--no-localhost', dest='localhost', action='store_false',
                     help='use the environment\'s DDS settings')
    parser.add_argument('--domain-id', type=int, metavar='N', help='ROS_DOMAIN_ID (0..101; default: inherited)')
    parser.add_argument('--log-level', choices=('debug', 'info', 'warn', 'error'), help='node log level')
    parser.add_argument('--stop-timeout', type=float, default=5.0, metavar='S',
                        help='seconds to wait after SIGINT (and again after SIGTERM) before escalating')
    parser.add_argument('--json', action='store_true', help='print a JSON summary at the end')
    parser.set_defaults(func=run)


def plan(nodes: Sequence[str], available: Callable[[str], bool] = launcher.node_available) -> tuple:
    """Split ``nodes`` into those to start and those skipped because their module does not exist."""
    start = [n for n in nodes if available(n)]
    skipped = [n for n in nodes if n not in start]
    return start, skipped


class _Stop(Exception):
    """Raised by the first SIGINT or SIGTERM to stop the suite."""


def run(args: argparse.Namespace) -> int:
    """Entry point of ``rcdpr sim``: start the simulated node suite, run it, stop it; 0 when every node exits
    cleanly."""
    if args.robot is not None:
        load_robot(args.robot)      # fail early (exit 2) on an unknown or invalid robot
    if args.duration is not None and not args.duration > 0:
        raise ConfigError(f'--duration: must be > 0, got {args.duration}')
    if args.domain_id is not None and not 0 <= args.domain_id <= launcher.MAX_DOMAIN_ID:
        raise ConfigError(f'--domain-id: must be in 0..{launcher.MAX_DOMAIN_ID}, got {args.domain_id}')
    params_files = launcher.default_params_files(args.params_file)
    try:
        env = launcher.localhost_env(args.domain_id) if args.localhost else None
    except FileNotFoundError as exc:
        raise ConfigError(f'--localhost: the loopback DDS profile is missing ({exc}); reinstall the package '
                          f'or pass --no-localhost') from exc
    if env is None and args.domain_id is not None:
        import os
        env = dict(os.environ, ROS_DOMAIN_ID=str(args.domain_id))
    start, skipped = plan(args.nodes)
    for name in skipped:
        print(f'rcdpr sim: skipping {name}: module rcdpr_ros.ros.{name} does not exist yet', flush=True)
    if not start:
        print('rcdpr sim: no node to start', file=sys.stderr)
        return 1

    group = launcher.ProcessGroup()
    early: list = []
    reason = 'duration elapsed'
    t0 = time.monotonic()
    with launcher.interrupt_once((signal.SIGINT, signal.SIGTERM), _Stop) as interrupt:
        try:
            from ..ros.lifecycle import bring_up_first

            def start_one(name: str):
                cmd = launcher.node_command(name, namespace=args.namespace or None, params_files=params_files,
                                            parameters={'robot': args.robot} if args.robot else {},
                                            log_level=args.log_level)
                return group.start(name, cmd, env)

            # the rig first, active and in its safe hold; only then the nodes that can command it
            rig_up = bring_up_first(start_one, start, 60.0) is not None
            if not rig_up:
                early, reason = [group['sim_hardware']], 'sim_hardware did not become active'
            else:
                print(f'rcdpr sim: started {", ".join(f"{p.name} (pid {p.pid})" for p in group.processes)}'
                      + (' with loopback-only DDS' if args.localhost else ''), flush=True)
            while rig_up and (args.duration is None or time.monotonic() - t0 < args.duration):
                early = group.exited()
                if early:
                    reason = f'{early[0].name} exited with code {early[0].returncode}'
                    break
                time.sleep(0.1)
        except _Stop:
            reason = 'interrupted'
        finally:
            interrupt.disarm()
            codes = group.stop_all(args.stop_timeout, args.stop_timeout)
    signals = {p.name: p.stop_signal for p in group.processes}
    ok = not early and all(c == 0 for c in codes.values())
    if args.json:
        print(json.dumps({'robot': args.robot or 'from the parameter files', 'started': start, 'skipped': skipped,
                          'reason': reason,
                          'exit_codes': codes, 'stop_signals': signals,
                          'seconds': round(time.monotonic() - t0, 3), 'ok': ok}))
    else:
        print(f'rcdpr sim: stopped ({reason}): '
              + ', '.join(f'{n} exit {c}' + (f' after {signals[n]}' if signals[n] else '') for n, c in codes.items()),
              flush=True)
    return 0 if ok else 1
