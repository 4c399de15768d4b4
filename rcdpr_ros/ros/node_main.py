"""The ``main()`` of every rcdpr_ros node (the ROS 2 Jazzy pattern of ``demo_nodes_py`` talker).

Usage in a node module::

    def main(args=None):
        return run_node(SimHardware, args)

    if __name__ == '__main__':
        sys.exit(main())

``run_node`` initialises rclpy (parsing ``--ros-args``), builds the node, spins it until Ctrl-C
(SIGINT) or an external shutdown (SIGTERM is turned into a shutdown by rclpy's signal handler), then
destroys the node and shuts rclpy down. Exit codes: 0 after a normal stop, 2 when the node could
not be built because of bad configuration (the one-line reason goes to stderr), 1 on any other
error (with the traceback).

A terminal Ctrl-C on ``ros2 launch`` sends SIGINT to the whole process group, and launch then
forwards a SIGINT of its own to every node: the second one arrives while the node is already
cleaning up. Python's default handler would raise ``KeyboardInterrupt`` inside ``destroy_node`` or
``try_shutdown`` (a traceback and exit code -2). ``run_node`` therefore handles SIGINT with
:func:`rcdpr_ros.launcher.interrupt_once`, installed before ``rclpy.init`` (rclpy's own handler
chains to it): the first SIGINT stops the spin as in the Jazzy demos, every later one -- and any
SIGINT once the clean-up has begun -- is absorbed, so the node ends with exit code 0 and no
traceback. SIGTERM and SIGKILL from a supervisor still escalate.

rclpy's SIGINT handler shuts the context down from another thread; when that happens while the
executor is taking a message, ``rclpy.spin`` can raise a ``RuntimeError`` from the C++ layer ("Unable
to convert call argument '0' to Python object") instead of ``ExternalShutdownException``. The node
was asked to stop and did, so that is a normal stop (exit 0) too. An error while the context is
still running keeps exit code 1.

Exceptions inside callbacks do not reach ``run_node``: every node wraps its callbacks with
:class:`rcdpr_ros.ros.callback_guard.CallbackGuard`.
"""
from __future__ import annotations

import sys
import traceback
from typing import Callable, Sequence

import rclpy
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.executors import ExternalShutdownException

from rcdpr_ros.core.errors import RcdprError
from rcdpr_ros.launcher import interrupt_once

__all__ = ['run_node', 'command_line_parameters', 'EXIT_OK', 'EXIT_ERROR', 'EXIT_CONFIG']

EXIT_OK, EXIT_ERROR, EXIT_CONFIG = 0, 1, 2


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
    with interrupt_once(restore=False) as interrupt:
        try:
            return _init_spin_clean_up(node_factory, args, interrupt)
        except KeyboardInterrupt:   # the first SIGINT came after the spin had ended for another reason
            return EXIT_OK


def _init_spin_clean_up(node_factory: Callable[[], 'rclpy.node.Node'], args: Sequence[str] | None,
                        interrupt) -> int:
    """The body of :func:`run_node` (inside its SIGINT handling); ``interrupt.disarm`` starts the clean-up."""
    node = None
    try:
        rclpy.init(args=list(args) if args is not None else None)
        overrides = command_line_parameters(sys.argv if args is None else args)
        node = node_factory(parameter_overrides=overrides) if overrides else node_factory()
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
        interrupt.disarm()   # from here on every SIGINT is absorbed: the clean-up runs to its end
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return EXIT_OK
