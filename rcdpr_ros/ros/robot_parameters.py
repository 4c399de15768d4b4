r"""Parameter specs shared by the nodes that model the robot (``model_node``, ``tension_allocator``,
``pose_controller``, ``sim_hardware``): ``robot``, ``formulation``, ``slider_status``,
``required_wrench_box``, ``autostart``.

Each function returns :class:`~rcdpr_ros.ros.parameters.ParameterSpec` rows with descriptions and
validators, so the nodes declare the same names with the same meaning. ``slider_status`` is a
runtime parameter: a node applies a change on its next cycle (see :class:`PendingRobot`), and the
rig shares it on the latched ``slider_status`` topic (:mod:`rcdpr_ros.ros.robot_node`).
"""
from __future__ import annotations

from typing import Any

import numpy as np

from rcdpr_ros.core.errors import ConfigError
from rcdpr_ros.core.robot import STATUSES, Robot
from rcdpr_ros.core.spatial import is_spatial
from rcdpr_ros.core.wrench import FORMULATIONS
from rcdpr_ros.ros.parameters import ParameterSpec, one_of

__all__ = ['robot_spec', 'formulation_spec', 'PAPER_IN_CLOSED_LOOP', 'slider_status_spec', 'required_wrench_box_spec',
           'required_wrench_set', 'autostart_spec', 'PendingRobot']


def robot_spec() -> ParameterSpec:
    """``robot``: bundled robot name or YAML path (read-only)."""
    return ParameterSpec('robot', 'lab_4prpr', 'Robot description: a bundled name (lab_4prpr, paper_4prpr, '
                         'paper_3rpr_1prpr, paper_4rpr) or a path to a robot YAML file.', read_only=True,
                         validator=lambda v: None if v.strip() else 'must not be empty')


#: Why the nodes that command the rig (``tension_allocator``, ``pose_controller``) refuse ``paper``.
PAPER_IN_CLOSED_LOOP = ("formulation 'paper' is refused for closed-loop control: its selectively non-reciprocal "
                        'slider wrenches do not act on a real rig, so the loop misjudges the available wrench set '
                        "and commands forces that do not give the wrench asked for (use 'statics'; the paper "
                        'model stays available to model_node and the analysis commands)')


def formulation_spec(read_only: bool = False, closed_loop: bool = False, robot: Any = None) -> ParameterSpec:
    """``formulation``: ``statics`` (physically consistent, default) or ``paper``.

    ``closed_loop``: the node commands the rig, so ``paper`` is refused (:data:`PAPER_IN_CLOSED_LOOP`).
    A spatial ``robot`` takes ``statics`` only (the paper's wrenches are not unique in 6D).
    """
    spatial = robot is not None and is_spatial(robot)
    allowed = one_of(*(('statics',) if spatial else FORMULATIONS))

    def closed_loop_formulation(value: str) -> str | None:
        return allowed(value) or (PAPER_IN_CLOSED_LOOP if value == 'paper' else None)

    return ParameterSpec('formulation', 'statics', 'Wrench model: statics (cables are two-force members, '
                         'sliders balance their cable\'s rail pull) or paper (the published model with slider '
                         'wrench columns' + ('; refused here: this node commands the rig' if closed_loop else '')
                         + ').', read_only=read_only, validator=closed_loop_formulation if closed_loop else allowed)


def slider_status_spec(robot: Robot, effect: str = 'the model') -> ParameterSpec:
    """``slider_status``: one of active|passive|locked per slider, default the robot file's.

    ``effect`` says what a change switches on the next cycle (in the description).
    """
    def status_ok(value: tuple) -> str | None:
        try:
            robot.with_slider_status(list(value))
        except ConfigError as exc:
            return str(exc)
        return None

    return ParameterSpec('slider_status', list(robot.slider_status), 'Status of each slider in slider order '
                         f'({", ".join(robot.slider_names)}): one of {list(STATUSES)}. Changing it switches '
                         f'{effect} on the next cycle; the change reaches every node of the rig through the '
                         'latched slider_status topic.',
                         type='string_array', validator=status_ok)


def required_wrench_box_spec() -> ParameterSpec:
    """``required_wrench_box``: [] (zero wrench), 3 values (a point) or 6 (box min then max)."""
    def box_ok(value: tuple) -> str | None:
        if len(value) not in (0, 3, 6):
            return (f'expected [] (zero wrench), 3 values (fx, fy, mz) or 6 (fx_min, fy_min, mz_min, fx_max, '
                    f'fy_max, mz_max), got {len(value)}')
        if len(value) == 6 and any(lo > hi for lo, hi in zip(value[:3], value[3:])):
            return f'box minimum {list(value[:3])} exceeds its maximum {list(value[3:])}'
        return None

    return ParameterSpec('required_wrench_box', [], 'Required wrench set of the capacity margin, platform '
                         'frame (N, N, N m): [] the zero wrench, [fx, fy, mz] a point, or [fx_min, fy_min, '
                         'mz_min, fx_max, fy_max, mz_max] a box.', type='double_array', range=(-1e6, 1e6),
                         validator=box_ok)


def autostart_spec() -> ParameterSpec:
    """``autostart``: a managed (lifecycle) node configures and activates itself at start-up."""
    return ParameterSpec('autostart', True, 'Managed node: configure and activate at start-up (true, so '
                         '`ros2 run` works alone); false: wait in unconfigured for `ros2 lifecycle set` or the '
                         'launch file.', read_only=True)


def required_wrench_set(value: tuple) -> Any:
    """The core's required-set argument of a ``required_wrench_box`` value (None, (3,) or (2, 3))."""
    if len(value) == 0:
        return None
    arr = np.asarray(value, dtype=float)
    return arr if arr.size == 3 else arr.reshape(2, 3)


class PendingRobot:
    """A slider-status change accepted by the parameter callback, applied by the node's next cycle.

    Parameters
    ----------
    base : Robot
        The robot as loaded (statuses from the file).
    status : sequence of str
        Statuses in force at start-up.
    """

    def __init__(self, base: Robot, status: Any):
        self.base = base
        self.robot = base.with_slider_status(list(status))
        self._pending: Robot | None = None

    def request(self, status: Any) -> None:
        """Record a new status (already validated); :meth:`take` returns it once."""
        self._pending = self.base.with_slider_status(list(status))

    @property
    def latest(self) -> Robot:
        """The robot of the newest accepted status (pending, else in force)."""
        return self._pending if self._pending is not None else self.robot

    def take(self) -> Robot | None:
        """The new robot if a change is pending (and make it current), else ``None``."""
        robot, self._pending = self._pending, None
        if robot is not None:
            self.robot = robot
        return robot
