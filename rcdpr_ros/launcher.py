r"""The suite's process and DDS toolkit: node list, loopback DDS, private network namespace, processes.

Used by ``rcdpr sim``, ``rcdpr demo``, the test harness (``tests/ros_harness.py``) and the node
benchmark (``benchmarks/bench_nodes.py``), so each of these jobs is written once:

* **the node list** (:data:`NODES`, :data:`CONTROL_NODES`, :data:`SLIDER_STATUS_ORDER`), also read by
  ``launch/sim.launch.py``;
* **loopback-only DDS**: :func:`localhost_env` builds the environment of a child process,
  :func:`isolate_dds` moves this process into a private network namespace (root only) and exports the
  same environment into ``os.environ``;
* **process supervision**, the small dependency-free stand-in for ``ros2 launch`` where ``launch_ros``
  is not installed: :func:`node_command` builds a node's command line (``python -m
  rcdpr_ros.ros.<node> --ros-args ...``), :class:`ManagedProcess` runs it with its output forwarded
  line by line under a ``[node]`` prefix, and :func:`stop_processes` stops processes with SIGINT, then
  SIGTERM, then SIGKILL after timeouts, each signal sent to the PID of a process it started and to
  nothing else. On Linux a started process gets a parent-death signal (``prctl(PR_SET_PDEATHSIG)``),
  so it dies with its parent even when the parent is killed with SIGKILL, and starts with SIGINT at its
  default action even when the launcher was started with SIGINT ignored (``cmd &`` in a script);
  :func:`interrupt_once` turns the first Ctrl-C into an exception and absorbs the ones that follow
  while the caller shuts down (the node ``main`` and ``rcdpr sim`` use it).

Public API
----------
``localhost_env(domain_id=None, base=None) -> dict``
    Environment for loopback-only DDS (``FASTRTPS_DEFAULT_PROFILES_FILE`` and
    ``FASTDDS_DEFAULT_PROFILES_FILE`` = :func:`dds_profile_path`, ``RMW_IMPLEMENTATION=rmw_fastrtps_cpp``,
    ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, optional ``ROS_DOMAIN_ID``).
``isolate_dds(domain_id, *, netns=True, no_netns_reason='') -> Isolation``
    Private network namespace (when possible and asked for) plus the loopback environment exported into
    ``os.environ``, for a process that creates DDS participants itself and starts the nodes.
``domain_id_for(pid=None, offset=0) -> int``
    A domain id in 1..101 derived from a process id (101 is the largest id whose Fast DDS ports stay
    below the Linux ephemeral range).
``node_command(node, *, namespace=None, params_files=(), parameters=None, remappings=None,
log_level=None) -> list``
    Command line of one node.
``node_available(node) -> bool``
    Whether ``rcdpr_ros.ros.<node>`` exists.
``ManagedProcess`` / ``ProcessGroup``
    A started process with captured, prefixed output and :meth:`~ManagedProcess.stop`; a group stops
    all its processes together (:meth:`ProcessGroup.stop_all`).
``stop_processes(processes, sigint_timeout=5.0, sigterm_timeout=3.0) -> dict``
    The SIGINT -> SIGTERM -> SIGKILL escalation on several processes at once; returns exit codes.
``interrupt_once(signals=(SIGINT,), exception=KeyboardInterrupt)``
    Context manager: the first signal raises, later ones are absorbed.
``enter_private_network_namespace() -> (bool, str)``
    Move the calling (main) thread into a new network namespace with only ``lo`` up (root only).
``default_params_files(user_files=None) -> list``
    The parameter files of the suite: ``config/control.yaml``, then ``user_files`` (``config/sim.yaml``
    by default).
"""
from __future__ import annotations

import collections
import contextlib
import ctypes
import fcntl
import importlib.util
import os
import signal
import socket
import struct
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator, Mapping, Sequence

import yaml

__all__ = ['NODES', 'CONTROL_NODES', 'SLIDER_STATUS_ORDER', 'DDS_PROFILE', 'DDS_ENV_KEYS', 'dds_profile_path',
           'share_path', 'localhost_env', 'domain_id_for', 'node_command', 'node_available', 'ManagedProcess',
           'ProcessGroup', 'stop_processes', 'Interrupt', 'interrupt_once', 'enter_private_network_namespace',
           'loopback_works', 'Isolation', 'isolate_dds', 'default_params_files', 'PARAMS_FILES']

PACKAGE = 'rcdpr_ros'
#: The node suite, in start order (the simulated hardware first, the controller last).
NODES = ('sim_hardware', 'model_node', 'tension_allocator', 'pose_controller')
#: The nodes that run with real drivers in place of ``sim_hardware`` (``use_sim_hardware:=false``).
CONTROL_NODES = NODES[1:]
#: Order in which a run-time ``slider_status`` change is set on the nodes: the hardware first (its
#: brakes act first), then the allocator (its command layout), then the model and the controller.
SLIDER_STATUS_ORDER = ('sim_hardware', 'tension_allocator', 'model_node', 'pose_controller')
#: Loopback-only Fast DDS profile, relative to the package share directory (or the source tree).
DDS_PROFILE = 'config/dds/fastdds_localhost.xml'
#: Largest ROS domain id whose Fast DDS ports stay below 32768 (Linux ephemeral ports).
MAX_DOMAIN_ID = 101
#: Parameter files of the suite, relative to the package share directory, in the order they apply.
PARAMS_FILES = ('config/control.yaml', 'config/sim.yaml')


def share_path(relative: str) -> Path:
    """Path of a package data file: the installed share directory (colcon or pip), else the source tree.

    Raises
    ------
    FileNotFoundError
        The file is in none of them.
    """
    candidates = []
    try:  # colcon install: ament index
        from ament_index_python.packages import get_package_share_directory  # type: ignore
        candidates.append(Path(get_package_share_directory(PACKAGE)) / relative)
    except Exception:  # noqa: BLE001 - ament_index is optional (pip install)
        pass
    candidates.append(Path(sys.prefix) / 'share' / PACKAGE / relative)
    candidates.append(Path(__file__).resolve().parents[1] / relative)
    for c in candidates:
        if c.is_file():
            return c
    raise FileNotFoundError(f'{relative}: not found in {[str(c.parent) for c in candidates]}')


def dds_profile_path() -> Path:
    """The loopback-only Fast DDS XML profile (``config/dds/fastdds_localhost.xml``)."""
    return share_path(DDS_PROFILE)


def domain_id_for(pid: int | None = None, offset: int = 0) -> int:
    """ROS domain id in ``1..101`` derived from ``pid`` (this process by default) plus ``offset``.

    Domain 0, the default of every ROS 2 tool, is never returned. Parallel test runs get different ids
    with high probability; within one run, pass increasing ``offset`` values for separate scenarios.
    """
    pid = os.getpid() if pid is None else int(pid)
    return 1 + (pid * 7 + int(offset)) % MAX_DOMAIN_ID


#: Variables of :func:`localhost_env` that :func:`isolate_dds` exports into this process.
DDS_ENV_KEYS = ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE', 'RMW_IMPLEMENTATION',
                'ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_DOMAIN_ID')
#: Variables :func:`localhost_env` removes (they would widen or redirect discovery).
DDS_CONFLICTING_KEYS = ('ROS_LOCALHOST_ONLY', 'ROS_STATIC_PEERS', 'ROS_DISCOVERY_SERVER')


def localhost_env(domain_id: int | None = None, base: Mapping[str, str] | None = None) -> dict:
    """Environment that keeps DDS on 127.0.0.1 (see ``config/dds/fastdds_localhost.xml``).

    Parameters
    ----------
    domain_id : int, optional
        Sets ``ROS_DOMAIN_ID`` (0..101); inherited from ``base`` when omitted.
    base : mapping, optional
        Starting environment (``os.environ`` by default); not modified.
    """
    env = dict(os.environ if base is None else base)
    profile = str(dds_profile_path())
    env['FASTRTPS_DEFAULT_PROFILES_FILE'] = profile
    env['FASTDDS_DEFAULT_PROFILES_FILE'] = profile
    env['RMW_IMPLEMENTATION'] = 'rmw_fastrtps_cpp'
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    for key in DDS_CONFLICTING_KEYS:  # ROS_LOCALHOST_ONLY is deprecated in Jazzy and conflicts with the range
        env.pop(key, None)
    env['PYTHONUNBUFFERED'] = '1'
    if domain_id is not None:
        if not 0 <= int(domain_id) <= MAX_DOMAIN_ID:
            raise ValueError(f'domain_id: must be in 0..{MAX_DOMAIN_ID}, got {domain_id}')
        env['ROS_DOMAIN_ID'] = str(int(domain_id))
    return env


def node_available(node: str) -> bool:
    """True when the module ``rcdpr_ros.ros.<node>`` exists (nodes of the suite may be missing)."""
    try:
        return importlib.util.find_spec(f'{PACKAGE}.ros.{node}') is not None
    except ModuleNotFoundError:
        return False


def _ros_value(value) -> str:
    """A parameter value in the YAML syntax of ``-p name:=value``."""
    if isinstance(value, tuple):
        value = list(value)
    text = yaml.safe_dump(value, default_flow_style=True, width=1 << 20).strip()
    if text.endswith('\n...'):
        text = text[:-4].strip()
    elif text.endswith('...'):
        text = text[:-3].strip()
    return text


def node_command(node: str, *, namespace: str | None = None, params_files: Sequence[str | os.PathLike] = (),
                 parameters: Mapping[str, object] | None = None, remappings: Mapping[str, str] | None = None,
                 log_level: str | None = None, python: str | None = None) -> list:
    """Command line that runs one node of the suite as ``python -m rcdpr_ros.ros.<node> --ros-args ...``.

    Parameters
    ----------
    node : str
        Module name in :mod:`rcdpr_ros.ros` (e.g. ``'sim_hardware'``).
    namespace : str, optional
        ROS namespace of the node (``__ns``).
    params_files : sequence of paths
        ``--params-file`` arguments, applied in order.
    parameters : mapping, optional
        ``-p name:=value`` overrides (after the files), values as Python objects.
    remappings : mapping, optional
        ``-r from:=to`` topic remappings.
    log_level : str, optional
        ``--log-level`` (e.g. ``'warn'``).
    python : str, optional
        Interpreter (``sys.executable`` by default).
    """
    cmd = [python or sys.executable, '-m', f'{PACKAGE}.ros.{node}', '--ros-args']
    if namespace:
        ns = namespace if namespace.startswith('/') else '/' + namespace
        cmd += ['-r', f'__ns:={ns}']
    for f in params_files:
        cmd += ['--params-file', str(f)]
    for name, value in (parameters or {}).items():
        cmd += ['-p', f'{name}:={_ros_value(value)}']
    for src, dst in (remappings or {}).items():
        cmd += ['-r', f'{src}:={dst}']
    if log_level:
        cmd += ['--log-level', log_level]
    return cmd


OutputSink = Callable[[str], None]


def _print_sink(line: str) -> None:
    sys.stdout.write(line + '\n')
    sys.stdout.flush()


_PR_SET_PDEATHSIG = 1


def _libc_function(name: str, argtypes: list, restype: Any) -> Callable | None:
    """Function ``name`` of the C library on Linux, else ``None``."""
    if not sys.platform.startswith('linux'):
        return None
    try:
        function = getattr(ctypes.CDLL(None, use_errno=True), name)
    except (OSError, AttributeError):
        return None
    function.argtypes = argtypes
    function.restype = restype
    return function


_PRCTL = _libc_function('prctl', [ctypes.c_int] + [ctypes.c_ulong] * 4, ctypes.c_int)
_SIGNAL = _libc_function('signal', [ctypes.c_int, ctypes.c_void_p], ctypes.c_void_p)


def _child_set_up_hook(sig: int | None) -> Callable[[], None] | None:
    """A ``preexec_fn``: SIGINT back to its default action and, if ``sig``, a parent-death signal.

    Runs in the forked child before ``exec``, through C functions resolved in the parent (no import,
    no lock taken, no Python signal API, which only the main thread may call):

    * SIGINT is set to its default action. A launcher started in the background by a shell without
      job control (``cmd &`` in a script or a Makefile) inherits SIGINT *ignored*, and an ignored
      signal stays ignored across ``exec``: its children would then not see the SIGINT that starts
      every stop here, and each stop would wait for the SIGTERM. (A handler set by the parent is reset
      by ``exec`` anyway; only the ignore survives.)
    * ``prctl(PR_SET_PDEATHSIG, sig)`` makes the child receive ``sig`` when the thread that started it
      dies; then the child checks that the parent did not die between the fork and the ``prctl`` (and
      exits at once if it did). The signal survives the ``exec``.

    ``None`` where the platform has neither function.
    """
    libc_signal = _SIGNAL
    prctl = _PRCTL if sig is not None else None
    if libc_signal is None and prctl is None:
        return None
    parent, signum, sigint = os.getpid(), int(sig or 0), int(signal.SIGINT)

    def hook() -> None:
        if libc_signal is not None:
            libc_signal(sigint, None)      # SIG_DFL
        if prctl is not None:
            prctl(_PR_SET_PDEATHSIG, signum, 0, 0, 0)
            if os.getppid() != parent:
                os._exit(1)

    return hook


class ManagedProcess:
    """A child process whose output is captured (and optionally forwarded) line by line.

    Parameters
    ----------
    name : str
        Used as the output prefix ``[name]``.
    cmd : sequence of str
    env : mapping, optional
    sink : callable, optional
        Receives each prefixed output line; ``print`` to stdout by default, ``None`` keeps the output
        only in :attr:`lines`.
    keep_lines : int
        How many of the last output lines :attr:`lines` keeps.
    cwd : str, optional
        Working directory of the child.
    parent_death_signal : int or None
        Signal the child receives when its parent dies (``signal.SIGKILL`` by default; Linux only,
        ``None`` for none), set with ``prctl(PR_SET_PDEATHSIG)`` in a ``preexec_fn`` that takes no
        lock, so it is safe with other threads running. The kernel sends it when the *thread* that
        started the child ends, so start long-lived processes from the main thread (as ``rcdpr sim``,
        ``rcdpr demo``, the test harness and the benchmarks do). A node killed this way cannot say
        goodbye on DDS; its peers see its liveliness lease expire.

    The child runs in its own session (``start_new_session``), so a Ctrl-C in the terminal reaches only
    the launcher, which then stops the children in order.
    """

    def __init__(self, name: str, cmd: Sequence[str], env: Mapping[str, str] | None = None, *,
                 sink: OutputSink | None = _print_sink, keep_lines: int = 2000, cwd: str | None = None,
                 parent_death_signal: int | None = signal.SIGKILL):
        self.name = name
        self.cmd = list(cmd)
        self.lines: collections.deque = collections.deque(maxlen=keep_lines)
        self._sink = sink
        self._lock = threading.Lock()
        self.started_at = time.monotonic()
        self.stop_signal: str | None = None
        self.popen = subprocess.Popen(self.cmd, env=dict(env) if env is not None else None, cwd=cwd,
                                      stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                      stderr=subprocess.STDOUT, text=True, bufsize=1, errors='replace',
                                      start_new_session=True, preexec_fn=_child_set_up_hook(parent_death_signal))
        self._reader = threading.Thread(target=self._read, name=f'output-{name}', daemon=True)
        self._reader.start()

    @property
    def pid(self) -> int:
        """Process id of the child."""
        return self.popen.pid

    @property
    def returncode(self) -> int | None:
        """Exit code (negative: killed by a signal), or ``None`` while it runs."""
        return self.popen.poll()

    @property
    def running(self) -> bool:
        """True while the child has not exited."""
        return self.popen.poll() is None

    def _read(self) -> None:
        assert self.popen.stdout is not None
        for raw in self.popen.stdout:
            line = raw.rstrip('\n')
            with self._lock:
                self.lines.append(line)
            if self._sink is not None:
                try:
                    self._sink(f'[{self.name}] {line}')
                except Exception:  # noqa: BLE001 - a closed stdout must not kill the reader
                    pass
        self.popen.stdout.close()

    def output(self) -> str:
        """Captured output so far (last ``keep_lines`` lines)."""
        with self._lock:
            return '\n'.join(self.lines)

    def wait_for_output(self, text: str, timeout: float) -> bool:
        """Wait until a captured line contains ``text``; False on timeout or process exit."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self._lock:
                if any(text in line for line in self.lines):
                    return True
            if not self.running:
                time.sleep(0.05)  # let the reader drain the pipe
                with self._lock:
                    return any(text in line for line in self.lines)
            time.sleep(0.02)
        return False

    def send_signal(self, sig: int) -> None:
        """Send ``sig`` to this process (by its PID) if it is still running."""
        if self.popen.poll() is None:
            try:
                os.kill(self.popen.pid, sig)
            except ProcessLookupError:
                pass

    def wait(self, timeout: float | None = None) -> int | None:
        """Exit code, or ``None`` if still running after ``timeout`` seconds."""
        try:
            return self.popen.wait(timeout)
        except subprocess.TimeoutExpired:
            return None

    def stop(self, sigint_timeout: float = 5.0, sigterm_timeout: float = 3.0) -> int:
        """Stop with SIGINT, then SIGTERM, then SIGKILL; returns the exit code (negative: killed by a signal)."""
        return stop_processes([self], sigint_timeout, sigterm_timeout)[self.name]

    def close(self) -> None:
        """Wait (up to 2 s) for the output reader thread to finish."""
        self._reader.join(timeout=2.0)


def stop_processes(processes: Iterable[ManagedProcess], sigint_timeout: float = 5.0,
                   sigterm_timeout: float = 3.0, kill_timeout: float = 3.0) -> dict:
    """Stop processes together: SIGINT to all, wait; SIGTERM to the rest, wait; SIGKILL to the rest.

    A Ctrl-C (SIGINT) that reaches the calling process while it stops them is absorbed (main thread
    only): the stop is bounded by the timeouts, and an exception in the middle of it would leave
    processes running.

    Returns
    -------
    dict
        ``name -> exit code``. Each process records the last signal it needed in ``stop_signal``
        (``None`` when it had already exited).
    """
    procs = list(processes)
    with interrupt_once() as stopping:
        stopping.disarm()
        for sig, timeout in ((signal.SIGINT, sigint_timeout), (signal.SIGTERM, sigterm_timeout),
                             (signal.SIGKILL, kill_timeout)):
            alive = [p for p in procs if p.running]
            if not alive:
                break
            for p in alive:
                p.stop_signal = signal.Signals(sig).name
                p.send_signal(sig)
            deadline = time.monotonic() + timeout
            for p in alive:
                p.wait(max(0.0, deadline - time.monotonic()))
    for p in procs:
        p.close()
    return {p.name: p.returncode for p in procs}


class ProcessGroup:
    """Processes started together and stopped together (a context manager that stops on exit).

    >>> with ProcessGroup() as group:                                  # doctest: +SKIP
    ...     group.start('sim_hardware', node_command('sim_hardware'), localhost_env(42))
    ...     time.sleep(5)
    """

    def __init__(self, *, sink: OutputSink | None = _print_sink):
        self.processes: list = []
        #: processes that exited and were started again by :meth:`restart` (oldest first)
        self.replaced: list = []
        self._sink = sink

    def start(self, name: str, cmd: Sequence[str], env: Mapping[str, str] | None = None,
              **kwargs) -> ManagedProcess:
        """Start a :class:`ManagedProcess` named ``name`` in this group; the name must be unused."""
        if any(p.name == name for p in self.processes):
            raise ValueError(f'process name {name!r} already used in this group')
        kwargs.setdefault('sink', self._sink)
        proc = ManagedProcess(name, cmd, env, **kwargs)
        self.processes.append(proc)
        return proc

    def restart(self, name: str, cmd: Sequence[str], env: Mapping[str, str] | None = None,
                **kwargs) -> ManagedProcess:
        """Start ``name`` again after it exited (a fault drill, a crash): the exited process moves to
        :attr:`replaced` (its exit code stays readable there) and the new one takes its place and order.

        Raises
        ------
        ValueError
            ``name`` is not in the group, or its process is still running (stop it first: this never
            signals a process).
        """
        old = self[name] if any(p.name == name for p in self.processes) else None
        if old is None:
            raise ValueError(f'process name {name!r} is not in this group')
        if old.running:
            raise ValueError(f'process {name!r} (pid {old.pid}) is still running')
        kwargs.setdefault('sink', self._sink)
        proc = ManagedProcess(name, cmd, env, **kwargs)
        self.processes[self.processes.index(old)] = proc
        self.replaced.append(old)
        return proc

    def __getitem__(self, name: str) -> ManagedProcess:
        for p in self.processes:
            if p.name == name:
                return p
        raise KeyError(name)

    def exited(self) -> list:
        """Processes that have already exited."""
        return [p for p in self.processes if not p.running]

    def stop_all(self, sigint_timeout: float = 5.0, sigterm_timeout: float = 3.0) -> dict:
        """Stop every process (latest started first gets its SIGINT first); returns exit codes."""
        return stop_processes(list(reversed(self.processes)), sigint_timeout, sigterm_timeout)

    def __enter__(self) -> 'ProcessGroup':
        return self

    def __exit__(self, *exc) -> None:
        self.stop_all()


class Interrupt:
    """State of an :func:`interrupt_once` block.

    Attributes
    ----------
    interrupted : bool
        One of the signals arrived inside the block.
    armed : bool
        The next signal raises (True until the first one arrives or :meth:`disarm` is called).
    """

    def __init__(self, exception: type):
        self.exception = exception
        self.interrupted = False
        self.armed = True

    def disarm(self) -> None:
        """Absorb every later signal, including the first: call it when the clean-up starts."""
        self.armed = False

    def _handle(self, signum, frame) -> None:  # noqa: ARG002
        self.interrupted = True
        if self.armed:
            self.armed = False
            if self.exception is not None:
                raise self.exception()


@contextlib.contextmanager
def interrupt_once(signals: Sequence[int] = (signal.SIGINT,), exception: type | None = KeyboardInterrupt, *,
                   restore: bool = True) -> Iterator[Interrupt]:
    """Within the block, the first of ``signals`` raises ``exception``; every later one is absorbed.

    A terminal Ctrl-C reaches every process of the foreground process group, and ``ros2 launch`` then
    forwards a SIGINT of its own: a process that is already shutting down gets a second SIGINT, which
    by default raises ``KeyboardInterrupt`` in the middle of its clean-up (a traceback and exit code
    -2). Inside this block the first signal stops the work as usual, and once it came (or
    :meth:`Interrupt.disarm` was called) the clean-up runs to its end whatever follows. SIGKILL, and
    every signal not in ``signals``, still work as escalation.

    Parameters
    ----------
    signals : sequence of int
        The signals to handle (SIGINT by default).
    exception : type or None
        Raised by the first signal (``KeyboardInterrupt`` by default). ``None`` raises nothing: the
        block polls :attr:`Interrupt.interrupted` and stops at a point of its choosing (the node
        ``main`` does, between two executor cycles).
    restore : bool
        Restore the previous handlers at the end of the block (default). ``False`` ignores the signals
        from then on (``SIG_IGN``, which also holds during interpreter shutdown, where Python would
        put back the default action; children started afterwards inherit it): for a process that
        exits right after the block.

    Handlers can only be set from the main thread; elsewhere the block changes nothing.
    """
    state = Interrupt(exception)
    main = threading.current_thread() is threading.main_thread()
    previous = {sig: signal.signal(sig, state._handle) for sig in signals} if main else {}
    try:
        yield state
    finally:
        state.disarm()
        for sig, old in previous.items():
            signal.signal(sig, old if restore else signal.SIG_IGN)


def default_params_files(user_files: Sequence[str] | None = None) -> list:
    """Parameter files of every node, in the order they apply (later files win).

    The package ``config/control.yaml`` first, then ``user_files`` (the package ``config/sim.yaml``
    when ``None``), as ``launch/sim.launch.py`` does. Package files that are not installed are left out.
    """
    out = []
    for rel in PARAMS_FILES if user_files is None else PARAMS_FILES[:1]:
        try:
            out.append(str(share_path(rel)))
        except FileNotFoundError:
            pass
    return out + list(user_files or [])


_CLONE_NEWNET = 0x40000000
_SIOCGIFFLAGS, _SIOCSIFFLAGS, _IFF_UP = 0x8913, 0x8914, 0x1


def _bring_loopback_up() -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        ifr = struct.pack('16sh22x', b'lo', 0)
        flags = struct.unpack('16sh22x', fcntl.ioctl(s, _SIOCGIFFLAGS, ifr))[1]
        fcntl.ioctl(s, _SIOCSIFFLAGS, struct.pack('16sh22x', b'lo', flags | _IFF_UP))


def loopback_works() -> bool:
    """True when a UDP datagram sent to 127.0.0.1 comes back within 1 s."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as rx, \
            socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
        rx.bind(('127.0.0.1', 0))
        rx.settimeout(1.0)
        tx.sendto(b'ping', rx.getsockname())
        return rx.recv(16) == b'ping'


def enter_private_network_namespace() -> tuple:
    """Move the calling thread into a new network namespace whose only interface is ``lo`` (up).

    Call it from the main thread before any DDS participant or thread exists; processes started from
    that thread afterwards inherit the namespace, so DDS traffic between them physically stays on
    127.0.0.1 and nothing outside can see it. Needs root (``CAP_SYS_ADMIN``).

    Returns
    -------
    (bool, str)
        Whether it worked, and why not (``'not root'``, ``'unshare(CLONE_NEWNET) failed: ...'``, ...).
    """
    if threading.current_thread() is not threading.main_thread():
        return False, 'not called from the main thread'
    if not hasattr(os, 'geteuid') or os.geteuid() != 0:
        return False, 'not root'
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.unshare(_CLONE_NEWNET) != 0:
        return False, f'unshare(CLONE_NEWNET) failed: {os.strerror(ctypes.get_errno())}'
    try:
        _bring_loopback_up()
        if not loopback_works():
            return False, 'loopback does not answer in the new namespace'
    except OSError as exc:
        return False, f'cannot bring lo up in the new namespace: {exc}'
    return True, ''


@dataclass(frozen=True)
class Isolation:
    """How :func:`isolate_dds` isolated this process's DDS traffic.

    Attributes
    ----------
    netns : bool
        The process is in a private network namespace whose only interface is ``lo``.
    reason : str
        Why it is not (``''`` when it is).
    domain_id : int
        ``ROS_DOMAIN_ID`` exported into ``os.environ``.
    """

    netns: bool
    reason: str
    domain_id: int

    @property
    def mode(self) -> str:
        """``'netns'`` or ``'loopback'`` (the loopback profile alone)."""
        return 'netns' if self.netns else 'loopback'

    def describe(self) -> str:
        """One line for a log: the mode, and why when it is not a namespace."""
        return 'private network namespace (loopback only)' if self.netns else \
            f'loopback profile only ({self.reason})'


def isolate_dds(domain_id: int | None = None, *, netns: bool = True, no_netns_reason: str = 'not requested'
                ) -> Isolation:
    """Keep the DDS traffic of this process and of the processes it starts afterwards on 127.0.0.1.

    With ``netns`` (and root) the calling thread first enters a private network namespace
    (:func:`enter_private_network_namespace`); in every case the variables of :func:`localhost_env`
    (:data:`DDS_ENV_KEYS`) are exported into ``os.environ`` and the ones that would widen discovery
    (:data:`DDS_CONFLICTING_KEYS`) removed. Call it from the main thread before the first DDS
    participant of this process exists.

    Parameters
    ----------
    domain_id : int, optional
        ``ROS_DOMAIN_ID`` (0..101); :func:`domain_id_for` this process when omitted.
    netns : bool
        Try the private network namespace (needs root; falls back to the loopback profile alone).
    no_netns_reason : str
        The reason reported when ``netns`` is False.
    """
    if netns:
        ok, reason = enter_private_network_namespace()
    else:
        ok, reason = False, no_netns_reason
    domain = domain_id_for() if domain_id is None else int(domain_id)
    env = localhost_env(domain)
    for key in DDS_ENV_KEYS:
        os.environ[key] = env[key]
    for key in DDS_CONFLICTING_KEYS:
        os.environ.pop(key, None)
    return Isolation(ok, reason, domain)
