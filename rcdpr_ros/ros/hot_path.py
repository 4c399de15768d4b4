r"""Options for the entities of high-rate topics (100 Hz - 1 kHz callbacks in rclpy).

rclpy's ``SingleThreadedExecutor`` polls every entity of a node on each wait: subscriptions,
publishers' and subscriptions' QoS event handlers (two per entity by default: incompatible QoS and
incompatible type), services (six parameter services plus the type-description service) and timers.
At 1 kHz that polling costs more than an allocation. The control nodes therefore create their
high-rate publishers and subscriptions without QoS event handlers (:func:`quiet_publisher`,
:func:`quiet_subscription`; lower-rate topics keep the default warnings) and start without the
type-description service (:func:`without_type_description_service`).
"""
from __future__ import annotations

from typing import Any

from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.parameter import Parameter

__all__ = ['quiet_publisher', 'quiet_subscription', 'without_type_description_service', 'ThrottledLogger']


def quiet_publisher() -> PublisherEventCallbacks:
    """Publisher event callbacks without the default (polled) QoS event handlers."""
    return PublisherEventCallbacks(use_default_callbacks=False)


def quiet_subscription() -> SubscriptionEventCallbacks:
    """Subscription event callbacks without the default (polled) QoS event handlers."""
    return SubscriptionEventCallbacks(use_default_callbacks=False)


def without_type_description_service(kwargs: dict) -> dict:
    """Node keyword arguments that start the node without the type-description service (unless the
    caller's ``parameter_overrides`` set ``start_type_description_service`` themselves)."""
    out = dict(kwargs)
    given = list(out.get('parameter_overrides') or [])
    if not any(p.name == 'start_type_description_service' for p in given):
        given.append(Parameter('start_type_description_service', value=False))
    out['parameter_overrides'] = given
    return out


class ThrottledLogger:
    """``warning`` / ``error`` at most once per ``period`` s per call site, checked before rclpy is called.

    rclpy's own ``throttle_duration_sec`` inspects the caller's frame (file system look-ups included) on
    every call, even when the message is then suppressed: about 0.1 ms, a lot for a check done for every
    1 kHz sample. This wrapper checks the time first and calls the logger only when it will print.
    """

    def __init__(self, logger: Any):
        self.logger = logger
        self._last: dict = {}

    def _ready(self, period: float) -> bool:
        import sys
        import time
        frame = sys._getframe(2)
        key = (frame.f_code.co_filename, frame.f_lineno)
        now = time.monotonic()
        if now - self._last.get(key, -1e300) < period:
            return False
        self._last[key] = now
        return True

    def warning(self, text: str, period: float = 1.0) -> None:
        """Log ``text`` as a warning unless this call site logged within ``period`` s."""
        if self._ready(period):
            self.logger.warning(text)

    def error(self, text: str, period: float = 1.0) -> None:
        """Log ``text`` as an error unless this call site logged within ``period`` s."""
        if self._ready(period):
            self.logger.error(text)
