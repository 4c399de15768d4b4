"""Named QoS profiles of the rcdpr_ros topics (one place, so publishers and subscribers match).

Each function returns a fresh :class:`rclpy.qos.QoSProfile` (profiles are mutable; never share one).

=================== ============ ============= =========== ========================================
profile             reliability  durability    history     topics
=================== ============ ============= =========== ========================================
``sensor_data``     best effort  volatile      keep last 5 ``joint_states``, ``platform_pose``
``commands``        reliable     volatile      keep last 1 ``actuator_commands``, setpoints
``latched``         reliable     transient     keep last 1 static summaries (robot description,
                                 local                     available wrench set markers)
``diagnostics``     reliable     volatile      keep last 10 ``/diagnostics``
=================== ============ ============= =========== ========================================

Compatibility rules worth remembering: a best-effort subscriber receives from a reliable publisher,
but a reliable subscriber does **not** receive from a best-effort publisher; a transient-local
subscriber does not match a volatile publisher. Subscribe to ``joint_states`` with
:func:`sensor_data` (as ``robot_state_publisher`` does) and publish commands with :func:`commands`.

Nodes pass ``qos_overriding_options=QoSOverridingOptions.with_default_policies()`` when they create
entities, so users can override reliability/depth/... per topic with ``qos_overrides.<topic>.*``
parameters instead of editing code.
"""
from __future__ import annotations

from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy,
                       qos_profile_sensor_data)

__all__ = ['sensor_data', 'commands', 'latched', 'diagnostics', 'PROFILES', 'by_name']


def sensor_data() -> QoSProfile:
    """Best effort, volatile, keep last 5: high-rate measurements where the newest sample matters."""
    p = qos_profile_sensor_data
    return QoSProfile(history=p.history, depth=p.depth, reliability=p.reliability, durability=p.durability)


def commands() -> QoSProfile:
    """Reliable, volatile, keep last 1: only the newest command matters, but it must arrive."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def latched() -> QoSProfile:
    """Reliable, transient local, keep last 1: late joiners get the last summary (``latched`` topic)."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


def diagnostics() -> QoSProfile:
    """Reliable, volatile, keep last 10: the ``/diagnostics`` default of ``diagnostic_updater``."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


#: Profile factories by name.
PROFILES = {'sensor_data': sensor_data, 'commands': commands, 'latched': latched, 'diagnostics': diagnostics}


def by_name(name: str) -> QoSProfile:
    """Fresh profile by name (``sensor_data``, ``commands``, ``latched``, ``diagnostics``)."""
    try:
        return PROFILES[name]()
    except KeyError:
        raise ValueError(f'qos profile {name!r} is not one of {sorted(PROFILES)}') from None
