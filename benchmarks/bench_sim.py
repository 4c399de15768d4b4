#!/usr/bin/env python3
"""Benchmark of the rig simulator step (``rcdpr_ros.core.sim``), the per-millisecond cost of sim_hardware.

For each bundled robot it times, in the same run:

* ``step``      one fixed step of :class:`~rcdpr_ros.core.sim.RigSimulator` (what ``sim_hardware`` runs
  ``rate_hz`` times per second), with a fresh command every 10 steps;
* ``geometry``  one :func:`~rcdpr_ros.core.kinematics.cable_geometry` call (``check=False``), the
  baseline the step is built on;

and reports p50 / p99 / max (us), the ratio step / geometry, and the CPU share of one core at 1 kHz.
Goal: p50 <= 250 us per step (25 % of one core at 1 kHz on the reference 2-core machine).
``--json`` prints one JSON object; ``--check`` exits 1 when the goal is missed.
"""
from __future__ import annotations

import argparse
import gc
import json
import os
import sys
import time

import numpy as np

from rcdpr_ros.core.kinematics import cable_geometry
from rcdpr_ros.core.robot import load_robot
from rcdpr_ros.core.sim import RigSimulator

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _common as C  # noqa: E402

ROBOTS = ('lab_4prpr', 'paper_4prpr', 'paper_3rpr_1prpr', 'paper_4rpr')
GOAL_P50_US = 250.0


def bench_robot(name: str, steps: int) -> dict:
    robot = load_robot(name)
    sim = RigSimulator(robot)
    rng = np.random.default_rng(0)
    m = len(robot.actuator_names)
    lo = np.r_[robot.tension_min, robot.slider_force_min[list(robot.active_sliders)]]
    hi = np.r_[robot.tension_max, robot.slider_force_max[list(robot.active_sliders)]]
    mid, half = 0.5 * (lo + hi), 0.05 * (hi - lo)
    step_t, geom_t = [], []
    pose, sliders = sim.state.pose, sim.state.sliders
    gc.disable()
    try:
        for k in range(steps):
            if k % 10 == 0:
                sim.set_command(mid + half * rng.uniform(-1.0, 1.0, m))
            t0 = time.perf_counter()
            sim.step()
            step_t.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            cable_geometry(robot, pose, sliders, check=False)
            geom_t.append(time.perf_counter() - t0)
    finally:
        gc.enable()
    step_p, geom_p = C.percentiles(step_t), C.percentiles(geom_t)
    return {'robot': name, 'steps': steps, 'step_us': step_p, 'geometry_us': geom_p,
            'ratio_p50': step_p['p50'] / geom_p['p50'], 'cpu_share_at_1khz': step_p['p50'] * 1e-3,
            'finite': bool(np.all(np.isfinite(sim.state.pose)))}


def main(argv: list | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--steps', type=int, default=5000, help='steps per robot (default 5000 = 5 s simulated)')
    parser.add_argument('--json', action='store_true')
    parser.add_argument('--check', action='store_true', help='exit 1 when the goal is missed')
    args = parser.parse_args(argv)
    results = [bench_robot(name, args.steps) for name in ROBOTS]
    ok = all(r['step_us']['p50'] <= GOAL_P50_US and r['finite'] for r in results)
    if args.json:
        print(json.dumps({'goal_p50_us': GOAL_P50_US, 'ok': ok, 'results': results}))
    else:
        print(f'{"robot":<18} {"step p50/p99/max (us)":>24} {"geometry p50 (us)":>18} {"ratio":>6} {"1 kHz CPU":>9}')
        for r in results:
            s = r['step_us']
            print(f'{r["robot"]:<18} {s["p50"]:8.1f}{s["p99"]:8.1f}{s["max"]:8.1f} {r["geometry_us"]["p50"]:18.1f} '
                  f'{r["ratio_p50"]:6.2f} {100 * r["cpu_share_at_1khz"]:8.1f}%')
        print(f'goal p50 <= {GOAL_P50_US:g} us: {"met" if ok else "MISSED"}')
    return 0 if (ok or not args.check) else 1


if __name__ == '__main__':
    sys.exit(main())
