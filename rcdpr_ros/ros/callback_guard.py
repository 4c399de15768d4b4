r"""Last line of defence of every node callback: an unexpected exception never kills the node.

Each callback handles the errors it expects (bad messages, solver trouble: typed
:class:`~rcdpr_ros.core.errors.RcdprError`\ s) itself, with a specific diagnostic. A bug or an
unforeseen input can still raise something else; in rclpy that exception leaves ``spin`` and the
process exits. :class:`CallbackGuard` wraps the callbacks given to ``create_subscription`` /
``create_timer`` so that such an exception is

* logged (the traceback the first time per callback, then one throttled line),
* counted and said on ``/diagnostics`` (status ``<node>: callbacks``, level ERROR while errors
  keep coming, WARN for ``recent_s`` seconds after the last one, OK otherwise),
* and swallowed: the cycle is skipped and the node keeps its last safe output (the rig's command
  watchdog covers a controller that stops answering).

``KeyboardInterrupt`` and ``SystemExit`` are not caught.
"""
from __future__ import annotations

import functools
import time
import traceback
from typing import Any, Callable

from diagnostic_msgs.msg import DiagnosticStatus

from rcdpr_ros.ros import conversions

__all__ = ['CallbackGuard']


class CallbackGuard:
    """Wraps node callbacks; reports what they raised.

    Parameters
    ----------
    logger : rclpy logger
        The node's logger.
    status_name : str
        Name of the diagnostic status (``'<node>: callbacks'``).
    hardware_id : str
        ``hardware_id`` of the status (the robot name).
    recent_s : float
        How long after the last error the status stays WARN (s).
    """

    def __init__(self, logger: Any, status_name: str, hardware_id: str = '', recent_s: float = 10.0):
        self.logger = logger
        self.status_name = status_name
        self.hardware_id = hardware_id
        self.recent_s = float(recent_s)
        self.errors: dict = {}
        self.last_error = ''
        self._last_time = -float('inf')
        self._last_log: dict = {}
        self._errors_at_last_status = 0

    @property
    def total(self) -> int:
        """Number of unexpected exceptions caught so far, over every callback."""
        return sum(self.errors.values())

    def wrap(self, callback: Callable, what: str) -> Callable:
        """``callback`` with unexpected exceptions caught and reported; ``what`` names it (e.g. a topic)."""
        @functools.wraps(callback)
        def guarded(*args: Any) -> Any:
            try:
                return callback(*args)
            except Exception as exc:  # noqa: BLE001 - the point of the guard
                self._report(what, exc)
                return None
        return guarded

    def _report(self, what: str, exc: Exception) -> None:
        first = what not in self.errors
        self.errors[what] = self.errors.get(what, 0) + 1
        self.last_error = f'{what}: {type(exc).__name__}: {exc}'
        now = time.monotonic()
        self._last_time = now
        if first:
            self.logger.error(f'unexpected error in the {what} callback (cycle skipped, node keeps running):\n'
                              + ''.join(traceback.format_exception(type(exc), exc, exc.__traceback__)))
            self._last_log[what] = now
        elif now - self._last_log.get(what, -float('inf')) >= 1.0:
            self.logger.error(f'unexpected error in the {what} callback ({self.errors[what]} so far): '
                              f'{type(exc).__name__}: {exc}')
            self._last_log[what] = now

    def status(self) -> DiagnosticStatus:
        """The ``<node>: callbacks`` diagnostic status."""
        total = self.total
        new = total - self._errors_at_last_status
        self._errors_at_last_status = total
        if total == 0:
            level, message = 'OK', 'no unexpected error'
        elif new > 0:
            level, message = 'ERROR', f'{new} unexpected error(s) since the last report; last: {self.last_error}'
        elif time.monotonic() - self._last_time < self.recent_s:
            level, message = 'WARN', f'{total} unexpected error(s) so far; last: {self.last_error}'
        else:
            level, message = 'OK', f'no unexpected error for {self.recent_s:g} s ({total} before)'
        values = {'unexpected_errors': total, 'last_error': self.last_error,
                  **{f'errors_in_{k}': v for k, v in self.errors.items()}}
        return conversions.diagnostic_status(self.status_name, level, message, values,
                                             hardware_id=self.hardware_id)
