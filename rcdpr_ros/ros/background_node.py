r"""An rclpy node that runs in the background of a Python program: its own context and executor thread.

:class:`BackgroundNode` is the one in-process node of the project's tools: the conductor of
``rcdpr demo`` (:mod:`rcdpr_ros.ros.conductor`), the probe of the DDS tests (``tests/ros_harness.py``)
and the probe of the node benchmark (``benchmarks/bench_nodes.py``). It

* initialises a private :class:`rclpy.context.Context` (optionally in a given ROS domain) **without**
  rclpy's signal handlers, so a Ctrl-C stays with the program that owns it;
* creates one node in that context and spins it with a ``SingleThreadedExecutor`` in a daemon thread,
  so callbacks run while the program's main thread waits, sends and decides;
* offers the small helpers every user needs: :meth:`~BackgroundNode.subscribe` (into an
  :class:`Inbox`), :meth:`~BackgroundNode.publisher`, :meth:`~BackgroundNode.wait_for`,
  :meth:`~BackgroundNode.wait_for_subscribers`, :meth:`~BackgroundNode.call`,
  :meth:`~BackgroundNode.get_parameters` / :meth:`~BackgroundNode.set_parameters` of another node;
* stops in :meth:`~BackgroundNode.close` (also as a context manager): executor, context, thread, node.

rclpy is imported when the first node is built, so importing this module costs nothing and a program
can set up its DDS environment (:func:`rcdpr_ros.launcher.isolate_dds`) first.

Every wait is bounded: :meth:`~BackgroundNode.wait_for` polls a predicate until a timeout, service
calls time out and raise :class:`TimeoutError`.
"""
from __future__ import annotations

import threading
import time
from typing import Any, Callable, Mapping, Sequence

__all__ = ['BackgroundNode', 'Inbox', 'wait_for']


def wait_for(predicate: Callable[[], bool], timeout: float, interval: float = 0.02) -> bool:
    """Poll ``predicate`` until it is true (returns True) or ``timeout`` s pass (returns False).

    The predicate is evaluated at least once, also with ``timeout`` <= 0.
    """
    deadline = time.monotonic() + timeout
    while True:
        if predicate():
            return True
        if time.monotonic() >= deadline:
            return False
        time.sleep(interval)


class Inbox:
    """Messages received on one subscription, with their arrival times (thread-safe).

    Filled by the executor thread of a :class:`BackgroundNode`; read from any thread.

    Parameters
    ----------
    keep : int
        How many of the newest messages are kept (:attr:`count` counts them all).
    """

    def __init__(self, keep: int = 1000):
        self._lock = threading.Lock()
        self._messages: list = []
        self._keep = keep
        self.count = 0

    def _add(self, msg: Any) -> None:
        with self._lock:
            self._messages.append((time.monotonic(), msg))
            if len(self._messages) > self._keep:
                del self._messages[: len(self._messages) - self._keep]
            self.count += 1

    @property
    def latest(self) -> Any:
        """The newest message, or None."""
        with self._lock:
            return self._messages[-1][1] if self._messages else None

    def messages(self, since: float = -1.0) -> list:
        """Messages received after monotonic time ``since`` (s), oldest first."""
        with self._lock:
            return [m for t, m in self._messages if t > since]

    def clear(self) -> None:
        """Forget the kept messages (:attr:`count` goes on counting)."""
        with self._lock:
            self._messages.clear()


class BackgroundNode:
    """An rclpy node in its own context, spun by a ``SingleThreadedExecutor`` in a daemon thread.

    Parameters
    ----------
    name : str
        Node name.
    domain_id : int, optional
        ROS domain of the context (``ROS_DOMAIN_ID`` of the environment when omitted).
    namespace : str
        Namespace of the node; relative topic and service names (also the node names given to
        :meth:`set_parameters` / :meth:`get_parameters`) resolve in it.

    Attributes
    ----------
    node : rclpy.node.Node
    context : rclpy.context.Context
    executor : rclpy.executors.SingleThreadedExecutor
    """

    #: How long one ``spin_once`` of the background thread may block (s).
    SPIN_PERIOD_S = 0.05

    def __init__(self, name: str, domain_id: int | None = None, namespace: str = ''):
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from rclpy.signals import SignalHandlerOptions
        self.context = Context()
        kwargs = {} if domain_id is None else {'domain_id': int(domain_id)}
        rclpy.init(args=[], context=self.context, signal_handler_options=SignalHandlerOptions.NO, **kwargs)
        try:
            self.node = Node(name, namespace=namespace or '', context=self.context)
        except Exception:
            self.context.try_shutdown()
            raise
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._thread = threading.Thread(target=self._spin, name=f'spin-{name}', daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        from rclpy.executors import ExternalShutdownException
        try:
            while self.context.ok():
                self.executor.spin_once(timeout_sec=self.SPIN_PERIOD_S)
        except (ExternalShutdownException, KeyboardInterrupt):
            pass
        except Exception:  # noqa: BLE001 - the context was shut down under us
            if self.context.ok():
                raise

    # ----- topics --------------------------------------------------------------------------------
    def subscribe(self, topic: str, msg_type: type, qos_profile: Any, keep: int = 1000) -> Inbox:
        """Subscribe to ``topic``; the messages collect in the returned :class:`Inbox`."""
        inbox = Inbox(keep)
        self.node.create_subscription(msg_type, topic, inbox._add, qos_profile)
        return inbox

    def publisher(self, topic: str, msg_type: type, qos_profile: Any):
        """A publisher on ``topic`` (``rclpy.publisher.Publisher``)."""
        return self.node.create_publisher(msg_type, topic, qos_profile)

    def wait_for_subscribers(self, publisher: Any, count: int = 1, timeout: float = 10.0) -> bool:
        """Wait until ``publisher`` is matched by at least ``count`` subscriptions."""
        return wait_for(lambda: publisher.get_subscription_count() >= count, timeout)

    wait_for = staticmethod(wait_for)

    # ----- services ------------------------------------------------------------------------------
    def call(self, srv_type: type, service: str, request: Any, timeout: float = 5.0) -> Any:
        """Call ``service`` once and return its response.

        Raises
        ------
        TimeoutError
            The service did not appear, or did not answer, within ``timeout`` s (each).
        """
        client = self.node.create_client(srv_type, service)
        try:
            if not client.wait_for_service(timeout_sec=timeout):
                raise TimeoutError(f'service {service} not available within {timeout} s')
            future = client.call_async(request)
            if not wait_for(future.done, timeout):
                raise TimeoutError(f'service {service} did not answer within {timeout} s')
            return future.result()
        finally:
            self.node.destroy_client(client)

    def set_parameters(self, node_name: str, values: Mapping[str, Any], timeout: float = 5.0) -> list:
        """Set parameters of another node through its ``set_parameters`` service.

        Parameters
        ----------
        node_name : str
            Absolute (``/sim_hardware``) or relative to this node's namespace (``sim_hardware``).
        values : mapping
            ``name -> value`` (Python objects; tuples are sent as arrays).
        timeout : float
            Seconds to wait for the service, and again for its answer.

        Returns
        -------
        list of rcl_interfaces.msg.SetParametersResult
            One result (``successful``, ``reason``) per parameter, in order.
        """
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter
        req = SetParameters.Request()
        req.parameters = [Parameter(k, value=list(v) if isinstance(v, tuple) else v).to_parameter_msg()
                          for k, v in values.items()]
        return list(self.call(SetParameters, f'{node_name}/set_parameters', req, timeout).results)

    def get_parameters(self, node_name: str, names: Sequence[str], timeout: float = 5.0) -> dict:
        """Values of parameters of another node (``name -> Python value``); see :meth:`set_parameters`."""
        from rcl_interfaces.srv import GetParameters
        from rclpy.parameter import parameter_value_to_python
        req = GetParameters.Request(names=list(names))
        res = self.call(GetParameters, f'{node_name}/get_parameters', req, timeout)
        return {n: parameter_value_to_python(v) for n, v in zip(names, res.values)}

    # ----- end -----------------------------------------------------------------------------------
    def close(self) -> None:
        """Stop the executor and the context, join the thread, destroy the node (idempotent)."""
        try:
            self.executor.shutdown(timeout_sec=1.0)
        except Exception:  # noqa: BLE001 - already shut down
            pass
        self.context.try_shutdown()
        self._thread.join(timeout=2.0)
        try:
            self.node.destroy_node()
        except Exception:  # noqa: BLE001 - the context is already gone
            pass

    def __enter__(self) -> 'BackgroundNode':
        return self

    def __exit__(self, *exc) -> None:
        self.close()
