"""The ``main()`` of every rcdpr_ros node (the ROS 2 Jazzy pattern of ``demo_nodes_py`` talker).

Usage in a node module::

    def main(args=None):
        return run_node(SimHardware, args)

    if __name__ == '__main__':
        sys.exit(main())

``run_node`` initialises rclpy (parsing ``--ros-args``), builds the node, spins it until SIGINT
(Ctrl-C), SIGTERM or an external shutdown, then destroys the node and shuts rclpy down. Exit codes: 0
after a normal stop, 2 when the node could not be built because of bad configuration (the one-line
reason goes to stderr), 1 on any other error (with the traceback).

Stopping. A terminal Ctrl-C on ``ros2 launch`` sends SIGINT to the whole process group, and launch
then forwards a SIGINT of its own to every node, so the second one arrives while the node is already
stopping. With Python's default handler it raised ``KeyboardInterrupt`` inside ``destroy_node`` (a
traceback and exit code -2); with rclpy's handler the context is shut down from another thread while
a callback may still be publishing (a "publisher's context is invalid" traceback). ``run_node``
therefore handles SIGINT and SIGTERM itself (:func:`rcdpr_ros.launcher.interrupt_once`, installed
before ``rclpy.init``, rclpy's handlers off): the first signal only *requests* the stop, the spin loop
ends after the callback that is running (it polls the request every :data:`STOP_POLL_S`), then the
node is destroyed and rclpy shut down; every later signal is absorbed, and SIGINT and SIGTERM are
ignored from the end of the clean-up until the process has exited. No ``KeyboardInterrupt`` is ever
raised in a callback, in the executor or in the clean-up, so a node stopped this way ends with exit
code 0 and no traceback whatever the number of signals. A node whose callback hangs is ended by the
supervisor's SIGKILL (launch, ``rcdpr sim`` and the tests escalate to it).

An external shutdown (``rclpy.shutdown()`` from elsewhere) ends the spin with
``ExternalShutdownException``, also a normal stop; an exception raised by the executor while the
context is shut down (e.g. "Unable to convert call argument '0' to Python object" from the C++ layer)
is a normal stop too. An error while the context is still running keeps exit code 1.

Exceptions inside callbacks do not reach ``run_node``: every node wraps its callbacks with
:class:`rcdpr_ros.ros.callback_guard.CallbackGuard`.
"""
from __future__ import annotations

import signal
import sys
import traceback
from typing import Callable, Sequence

import rclpy
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions

from rcdpr_ros.core.errors import RcdprError
from rcdpr_ros.launcher import interrupt_once

__all__ = ['run_node', 'command_line_parameters', 'EXIT_OK', 'EXIT_ERROR', 'EXIT_CONFIG']

EXIT_OK, EXIT_ERROR, EXIT_CONFIG = 0, 1, 2
#: Longest time (s) the spin loop waits for work before it checks for a stop request.
STOP_POLL_S = 0.1
#: The signals that stop a node.
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


def command_line_parameters(args: Sequence[str]) -> list:
    """The ``-p name:=value`` / ``--param name:=value`` overrides of ``args`` (inside ``--ros-args``).

    rcl files a bare ``-p`` under the ``/**`` wildcard, so a ``/**/<node>:`` section of a parameter
    file wins over it; a user who types ``-p name:=value`` means it to win. :func:`run_node` passes
    these to the node as ``parameter_overrides``, which rclpy applies after rcl's. Node-qualified
    rules (``-p node:name:=value``) are left to rcl (they already win). Values are YAML, as for rcl.
    """
    import yaml
    from rclpy.parameter import Parameter
    out, inside, it = {}, False, iter(args)
    for token in it:
        if token == '--ros-args':
            inside = True
        elif token == '--':
            inside = False
        elif inside and token in ('-p', '--param'):
            rule = next(it, '')
            name, sep, text = rule.partition(':=')
            if not sep or ':' in name or not name:
                continue
            try:
                value = yaml.safe_load(text) if text else ''
                out[name] = Parameter(name, value=value)
            except (yaml.YAMLError, TypeError, ValueError):
                continue    # rcl parsed it already; a value rclpy cannot type stays rcl's
    return list(out.values())


def run_node(node_factory: Callable[[], 'rclpy.node.Node'], args: Sequence[str] | None = None) -> int:
    """Initialise rclpy, build ``node_factory()``, spin until shutdown, clean up; return the exit code.

    Parameters
    ----------
    node_factory : callable
        Usually the node class; called with no argument after ``rclpy.init``.
    args : sequence of str, optional
        Command-line arguments (``sys.argv`` when ``None``), including ``--ros-args ...``.
    """
    with interrupt_once(STOP_SIGNALS, exception=None, restore=False) as stop:
        return _init_spin_clean_up(node_factory, args, stop)


def _init_spin_clean_up(node_factory: Callable[[], 'rclpy.node.Node'], args: Sequence[str] | None,
                        stop) -> int:
    """The body of :func:`run_node`; ``stop.interrupted`` is the stop request (see the module docstring)."""
    node = executor = None
    try:
        rclpy.init(args=list(args) if args is not None else None, signal_handler_options=SignalHandlerOptions.NO)
        overrides = command_line_parameters(sys.argv if args is None else args)
        node = node_factory(parameter_overrides=overrides) if overrides else node_factory()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        while not stop.interrupted:
            executor.spin_once(timeout_sec=STOP_POLL_S)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (RcdprError, InvalidParameterValueException, InvalidParameterTypeException) as exc:
        name = getattr(node_factory, '__name__', 'node')
        print(f'{name}: configuration error: {exc}', file=sys.stderr, flush=True)
        return EXIT_CONFIG
    except Exception:  # noqa: BLE001 - report and exit non-zero instead of a bare crash
        if node is not None and not rclpy.ok():
            return EXIT_OK   # raised by the executor while the context was shut down from elsewhere
        traceback.print_exc()
        return EXIT_ERROR
    finally:
        if executor is not None:
            executor.shutdown(timeout_sec=1.0)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return EXIT_OK
