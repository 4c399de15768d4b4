"""Offline closed loop of a spatial robot: the core of the four nodes around the 6-DOF rig physics.

``run_goals`` closes :class:`SpatialPoseControlLoop` -> :class:`SpatialAllocationLoop` ->
:mod:`rcdpr_ros.core.spatial_sim` with :class:`SpatialConfigurationEstimator` on the measured joints,
control at ``control_hz``, physics at 1 kHz, and records every command.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from rcdpr_ros.core import spatial_sim as ssim
from rcdpr_ros.core.allocation import AllocationSettings
from rcdpr_ros.core.pose_control import PoseControlSettings, PoseGains
from rcdpr_ros.core.spatial_allocation_loop import SpatialAllocationLoop
from rcdpr_ros.core.spatial_estimation import SpatialConfigurationEstimator
from rcdpr_ros.core.spatial_pose_control import SPATIAL_ALLOCATOR, SPATIAL_GAINS, SpatialPoseControlLoop, se3_error

#: Gains of the offline loop: the spatial defaults of pose_controller.
GAINS = PoseGains(**SPATIAL_GAINS)


@dataclass
class LoopRecord:
    """What :func:`run_goals` saw: decisions, final errors (m, rad) and times per goal, every command."""

    decisions: list = field(default_factory=list)
    position_errors: list = field(default_factory=list)
    rotation_errors: list = field(default_factory=list)
    times: list = field(default_factory=list)
    commands: list = field(default_factory=list)
    statuses: list = field(default_factory=list)
    sliders: list = field(default_factory=list)


def run_goals(robot, goals, settle_s: float = 1.0, control_hz: float = 100.0, slider_speed: float = 0.5,
              max_speed=(0.6, 0.6, 0.5), timeout_s: float = 20.0) -> LoopRecord:
    """Send each goal when the previous move's reference ended ``settle_s`` ago; returns the record."""
    params = ssim.SpatialSimParameters()
    state = ssim.initial_state(robot)
    est = SpatialConfigurationEstimator(robot)
    settings = PoseControlSettings(gains=GAINS, slider_speed=slider_speed, max_speed=max_speed, planner_budget=256)
    ctl = SpatialPoseControlLoop(robot, settings)
    alloc = SpatialAllocationLoop(robot, settings=AllocationSettings(**SPATIAL_ALLOCATOR))
    active = list(robot.active_sliders)
    names = [robot.slider_names[j] for j in active]
    every = int(round(1.0 / (control_hz * params.dt)))
    rec = LoopRecord()
    cmd, goal, started, t = None, -1, 0.0, 0.0
    steps = int(timeout_s / params.dt)
    for k in range(steps):
        if k % every == 0:
            m = ssim.measure(robot, state)
            e = est.update(m.slider_positions, m.cable_lengths, m.slider_velocities, m.cable_length_rates, t)
            alloc.update_state(m.slider_positions, m.cable_lengths, m.slider_velocities, t)
            if goal < 0 or t - started > ctl.decision.duration + settle_s:
                if goal >= 0:
                    err = se3_error(goals[goal], state.pose(robot))
                    rec.position_errors.append(float(np.linalg.norm(err[:3])))
                    rec.rotation_errors.append(float(np.linalg.norm(err[3:])))
                    rec.times.append(t - started)
                    rec.sliders.append(state.sliders.copy())
                goal += 1
                if goal == len(goals):
                    break
                rec.decisions.append(ctl.set_goal(goals[goal], e.pose, e.sliders, t))
                started = t
            out = ctl.step(e.pose, e.twist, e.sliders, t)
            alloc.set_slider_targets(names, out.slider_targets[active], out.slider_velocities[active], t)
            a = alloc.command(out.wrench, 'world', t)
            cmd = a.command
            rec.commands.append(cmd.copy())
            rec.statuses.append(a.status)
        n = robot.n_cables
        state = ssim.step(robot, state, cmd[:n], cmd[n:], params)
        t += params.dt
    return rec
