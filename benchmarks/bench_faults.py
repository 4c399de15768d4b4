#!/usr/bin/env python3
"""Benchmark of the allocator's hot path under bad and extreme input, against its nominal cost.

What ``tension_allocator`` runs, timed in the same run on ``lab_4prpr`` (pure core, no DDS):

* ``state``          :meth:`~rcdpr_ros.core.allocation_loop.AllocationLoop.update_state` per joint-state sample
  (forward kinematics, warm-started, and the wrench Jacobian): the cost a joint_states flood multiplies;
* ``command``        :meth:`~rcdpr_ros.core.allocation_loop.AllocationLoop.command` on a feasible wrench (the
  baseline every ratio refers to);
* ``infeasible``     a wrench 10x outside the available wrench set (least-violation path);
* ``absurd_1e12`` / ``absurd_1e100``  wrenches of 1e12 N and 1e100 N (the BVLS fallback of the least
  squares; the first call of the process pays the import of ``scipy.optimize``, reported separately as
  ``first_absurd_ms``);
* ``invalid``        a NaN wrench rejected by the input check (what a malformed message costs).

Reports p50 / p99 / max (us) and the ratio p50 / p50(command). Goal: every command path p99 below
2 ms (a 500 Hz command rate on one core), and the joint-state path below 1 ms (a 1 kHz sensor stream
fits in one core). ``--json`` prints one JSON object; ``--check`` exits 1 when a goal is missed.
"""
from __future__ import annotations

import argparse
import gc
import json
import os
import sys
import time
import warnings

import numpy as np

from rcdpr_ros.core.allocation_loop import AllocationLoop
from rcdpr_ros.core.errors import InputError
from rcdpr_ros.core.kinematics import cable_lengths
from rcdpr_ros.core.robot import load_robot

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _common as C  # noqa: E402

COMMAND_P99_GOAL_US = 2000.0
STATE_P99_GOAL_US = 1000.0


def run(samples: int) -> dict:
    robot = load_robot('lab_4prpr')
    loop = AllocationLoop(robot)
    pose = np.array([0.15, -0.08, 0.05])
    sliders = robot.home_sliders()
    lengths = cable_lengths(robot, pose, sliders)
    loop.update_state(sliders, lengths, np.zeros(robot.n_sliders))
    rng = np.random.default_rng(0)
    wrenches = {
        'command': lambda: rng.uniform(-5.0, 5.0, 3) * [1.0, 1.0, 0.1],
        'infeasible': lambda: rng.uniform(-1.0, 1.0, 3) * [2000.0, 2000.0, 200.0],
        'absurd_1e12': lambda: 1e12 * rng.uniform(-1.0, 1.0, 3),
        'absurd_1e100': lambda: 1e100 * rng.uniform(-1.0, 1.0, 3),
    }
    out = {}
    with warnings.catch_warnings(), np.errstate(all='ignore'):
        warnings.simplefilter('ignore')
        t0 = time.perf_counter()
        loop.command(1e100 * np.array([1.0, -1.0, 0.3]), 'world', 0.0)   # first BVLS call of the process
        out['first_absurd_ms'] = 1e3 * (time.perf_counter() - t0)
        gc.disable()
        try:
            times = []
            for k in range(samples):
                noisy = lengths + 1e-7 * rng.standard_normal(robot.n_cables)
                t0 = time.perf_counter()
                loop.update_state(sliders, noisy, np.zeros(robot.n_sliders))
                times.append(time.perf_counter() - t0)
            out['state'] = C.percentiles(times)
            for name, make in wrenches.items():
                times, statuses = [], set()
                for k in range(samples):
                    w = make()
                    t0 = time.perf_counter()
                    result = loop.command(w, 'world', 0.01 * k)
                    times.append(time.perf_counter() - t0)
                    statuses.add(result.status)
                    assert np.all(np.isfinite(result.command))
                out[name] = {**C.percentiles(times), 'statuses': sorted(statuses)}
            times = []
            for k in range(samples):
                t0 = time.perf_counter()
                try:
                    loop.command([np.nan, 0.0, 0.0], 'world', 0.0)
                except InputError:
                    pass
                times.append(time.perf_counter() - t0)
            out['invalid'] = C.percentiles(times)
        finally:
            gc.enable()
    base = out['command']['p50']
    for name in ('state', 'infeasible', 'absurd_1e12', 'absurd_1e100', 'invalid'):
        out[name]['ratio_to_command'] = out[name]['p50'] / base
    paths = ('command', 'infeasible', 'absurd_1e12', 'absurd_1e100', 'invalid')
    out['goals'] = {'command_p99_us': COMMAND_P99_GOAL_US, 'state_p99_us': STATE_P99_GOAL_US,
                    'met': bool(all(out[p]['p99'] < COMMAND_P99_GOAL_US for p in paths)
                                and out['state']['p99'] < STATE_P99_GOAL_US)}
    return out


def main(argv: list | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--samples', type=int, default=2000, help='solves per path (default 2000)')
    parser.add_argument('--json', action='store_true', help='print one JSON object')
    parser.add_argument('--check', action='store_true', help='exit 1 when a goal is missed')
    args = parser.parse_args(argv)
    out = run(args.samples)
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        print(f'first 1e100 N command of the process: {out["first_absurd_ms"]:.1f} ms (scipy.optimize import)')
        print(f'{"path":<14} {"p50 us":>9} {"p99 us":>9} {"max us":>9} {"x command":>10}  statuses')
        for name in ('state', 'command', 'infeasible', 'absurd_1e12', 'absurd_1e100', 'invalid'):
            r = out[name]
            ratio = r.get('ratio_to_command', 1.0)
            print(f'{name:<14} {r["p50"]:9.1f} {r["p99"]:9.1f} {r["max"]:9.1f} {ratio:10.2f}  '
                  f'{",".join(r.get("statuses", []))}')
        print(f'goals (command paths p99 < {COMMAND_P99_GOAL_US:g} us, state p99 < {STATE_P99_GOAL_US:g} us): '
              f'{"met" if out["goals"]["met"] else "MISSED"}')
    return 1 if args.check and not out['goals']['met'] else 0


if __name__ == '__main__':
    sys.exit(main())
