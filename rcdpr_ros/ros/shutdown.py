r"""``main()`` of the control nodes: :func:`rcdpr_ros.ros.node_main.run_node` plus a clean stop under load.

rclpy's SIGINT handler shuts the context down from another thread; when that happens while the
executor is taking a message, ``rclpy.spin`` can raise a ``RuntimeError`` from the C++ layer ("Unable
to convert call argument '0' to Python object") instead of ``ExternalShutdownException``. The node
was asked to stop and did: :func:`run_control_node` reports that as a normal stop (exit 0), like
:func:`~rcdpr_ros.ros.node_main.run_node` does for ``ExternalShutdownException``. Any error while the
context is still running keeps exit code 1 with the traceback; configuration errors exit 2.
"""
from __future__ import annotations

import sys
import traceback
from typing import Callable, Sequence

import rclpy
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.executors import ExternalShutdownException

from rcdpr_ros.core.errors import RcdprError
from rcdpr_ros.ros.node_main import EXIT_CONFIG, EXIT_ERROR, EXIT_OK

__all__ = ['run_control_node']


def run_control_node(node_factory: Callable[[], 'rclpy.node.Node'], args: Sequence[str] | None = None) -> int:
    """Initialise rclpy, build ``node_factory()``, spin until shutdown, clean up; return the exit code."""
    rclpy.init(args=list(args) if args is not None else None)
    node = None
    try:
        node = node_factory()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (RcdprError, InvalidParameterValueException, InvalidParameterTypeException) as exc:
        name = getattr(node_factory, '__name__', 'node')
        print(f'{name}: configuration error: {exc}', file=sys.stderr, flush=True)
        return EXIT_CONFIG
    except Exception:  # noqa: BLE001 - report and exit non-zero instead of a bare crash
        if node is not None and not rclpy.ok():
            return EXIT_OK   # raised by the executor while a signal shut the context down
        traceback.print_exc()
        return EXIT_ERROR
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return EXIT_OK
