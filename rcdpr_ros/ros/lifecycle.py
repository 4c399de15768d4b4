r"""Managed-node (lifecycle) plumbing shared by ``sim_hardware`` and ``tension_allocator``.

rclpy's :class:`~rclpy.lifecycle.LifecycleNode` gives the ``ros2 lifecycle``-compatible services
(``~/change_state``, ``~/get_state``, ``~/get_available_states``, ``~/get_available_transitions``,
``~/get_transition_graph``) and the ``~/transition_event`` topic. :class:`LifecycleTracker` is the part
both nodes have in common on top of it (:class:`ManagedNode`, a ``LifecycleNode`` subclass):

=============== ======================================================================================
transition      what the node does
=============== ======================================================================================
configure       creates its publishers, subscriptions, timers and the ``slider_status`` link
activate        enables its lifecycle publishers (commands go out only now)
deactivate      disables them (the allocator stops answering; the rig goes to its hold)
cleanup         destroys the entities (back to unconfigured; parameters stay declared)
shutdown        destroys the entities if any (finalized)
=============== ======================================================================================

Parameters are declared, and the robot loaded, when the node is constructed, so ``ros2 param`` works
in every state and a bad robot file still ends the process with exit code 2. ``autostart: true`` (the
default, so ``ros2 run`` works alone) runs configure and activate at construction.

rclpy turns an exception inside a transition callback into ``ERROR`` without a word; these
callbacks log it (with the traceback) before they return ``ERROR``.
"""
from __future__ import annotations

import traceback
from typing import Callable

from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn

__all__ = ['ManagedNode', 'ACTIVE_LOG', 'bring_up_first']

#: The log line of a managed node that became active (``rcdpr sim`` and ``rcdpr demo`` wait for it).
ACTIVE_LOG = 'lifecycle: activate -> active'
#: The managed node that must be active before the others start: the rig, which then sits in its hold.
RIG = 'sim_hardware'


def bring_up_first(start: Callable[[str], object], names, timeout: float) -> float | None:
    """Start ``names`` in order; after the rig (``sim_hardware``) wait until it is active (in its hold).

    ``start(name)`` starts one node and returns its :class:`~rcdpr_ros.launcher.ManagedProcess`.
    Returns the seconds the rig took to become active (0.0 if it is not among ``names``), or ``None``
    if it did not within ``timeout``: then nothing after it is started.
    """
    import time
    took = 0.0
    for name in names:
        t0 = time.monotonic()
        proc = start(name)
        if name == RIG:
            if not proc.wait_for_output(ACTIVE_LOG, timeout):
                return None
            took = time.monotonic() - t0
    return took


class ManagedNode(LifecycleNode):
    """A lifecycle node whose subclass says what to create, destroy, enable and disable.

    Subclasses implement :meth:`create_entities` and :meth:`destroy_entities`, and may override
    :meth:`activated` / :meth:`deactivating`.

    Attributes
    ----------
    lifecycle_state : str
        ``unconfigured``, ``inactive``, ``active`` or ``finalized``.
    """

    def __init__(self, node_name: str, **kwargs):
        self.lifecycle_state = 'unconfigured'
        super().__init__(node_name, **kwargs)

    # ----- what subclasses provide ------------------------------------------------------------------
    def create_entities(self) -> None:
        """Create publishers, subscriptions and timers (``on_configure``)."""
        raise NotImplementedError

    def destroy_entities(self) -> None:
        """Destroy what :meth:`create_entities` made (``on_cleanup``, ``on_shutdown``)."""
        raise NotImplementedError

    def activated(self) -> None:
        """Called once the lifecycle publishers are enabled."""

    def deactivating(self) -> None:
        """Called before the lifecycle publishers are disabled (also on shutdown from active)."""

    # ----- state ------------------------------------------------------------------------------------
    @property
    def is_active(self) -> bool:
        """True in the ``active`` lifecycle state."""
        return self.lifecycle_state == 'active'

    @property
    def is_configured(self) -> bool:
        """True while the entities exist (inactive or active)."""
        return self.lifecycle_state in ('inactive', 'active')

    def autostart(self) -> None:
        """Configure, then activate (``autostart: true``); log if either fails."""
        for name, trigger in (('configure', self.trigger_configure), ('activate', self.trigger_activate)):
            if trigger() != TransitionCallbackReturn.SUCCESS:
                self.get_logger().error(f'autostart: {name} failed; the node stays {self.lifecycle_state}')
                return

    # ----- transition callbacks ---------------------------------------------------------------------
    def _transition(self, what: str, action: Callable[[], None], new_state: str) -> TransitionCallbackReturn:
        try:
            action()
        except Exception:  # noqa: BLE001 - rclpy would swallow it silently
            self.get_logger().error(f'{what} failed:\n{traceback.format_exc()}')
            return TransitionCallbackReturn.ERROR
        self.lifecycle_state = new_state
        self.get_logger().info(f'lifecycle: {what} -> {new_state}')   # (see ACTIVE_LOG)
        return TransitionCallbackReturn.SUCCESS

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Lifecycle configure transition: create the entities, go to inactive."""
        return self._transition('configure', self.create_entities, 'inactive')

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Lifecycle activate transition: activate the managed publishers, run :meth:`activated`, go to active."""
        def activate() -> None:
            if super(ManagedNode, self).on_activate(state) != TransitionCallbackReturn.SUCCESS:
                raise RuntimeError('a managed publisher refused to activate')
            self.activated()
        return self._transition('activate', activate, 'active')

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Lifecycle deactivate transition: run :meth:`deactivating`, deactivate the publishers, go to inactive."""
        def deactivate() -> None:
            self.deactivating()
            super(ManagedNode, self).on_deactivate(state)
        return self._transition('deactivate', deactivate, 'inactive')

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Lifecycle cleanup transition: destroy the entities, go to unconfigured."""
        return self._transition('cleanup', self.destroy_entities, 'unconfigured')

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Lifecycle shutdown transition: deactivate and destroy the entities as needed, go to finalized."""
        def shutdown() -> None:
            if self.is_active:
                self.deactivating()
            if self.is_configured:
                self.destroy_entities()
        return self._transition('shutdown', shutdown, 'finalized')
