r"""Start rcdpr_ros nodes as separate processes and stop them cleanly (used by ``rcdpr sim`` and the tests).

This is the small, dependency-free stand-in for ``ros2 launch`` where ``launch_ros`` is not
installed (pip/venv installs): it builds each node's command line (``python -m rcdpr_ros.ros.<node>
--ros-args ...``), the environment (optionally the loopback-only Fast DDS profile), forwards each
node's output line by line with a ``[node]`` prefix, and stops the nodes with SIGINT, then SIGTERM,
then SIGKILL after timeouts, each signal sent to the PID of a process it started and to nothing else.

Public API
----------
``localhost_env(domain_id=None, base=None) -> dict``
    Environment for loopback-only DDS (``FASTRTPS_DEFAULT_PROFILES_FILE`` and
    ``FASTDDS_DEFAULT_PROFILES_FILE`` = :func:`dds_profile_path`, ``RMW_IMPLEMENTATION=rmw_fastrtps_cpp``,
    ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, optional ``ROS_DOMAIN_ID``).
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
``enter_private_network_namespace() -> (bool, str)``
    Move the calling (main) thread into a new network namespace with only ``lo`` up (root only), so
    the processes started afterwards cannot reach any real network; used by ``rcdpr demo``.
``default_params_files(user_files=None) -> list``
    The parameter files of the suite: ``config/control.yaml``, then ``user_files`` (``config/sim.yaml``
    by default).
"""
from __future__ import annotations

import collections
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
from pathlib import Path
from typing import Callable, Iterable, Mapping, Sequence

import yaml

__all__ = ['NODES', 'DDS_PROFILE', 'dds_profile_path', 'share_path', 'localhost_env', 'domain_id_for',
           'node_command', 'node_available', 'ManagedProcess', 'ProcessGroup', 'stop_processes',
           'enter_private_network_namespace', 'default_params_files', 'PARAMS_FILES']

PACKAGE = 'rcdpr_ros'
#: The node suite, in start order (the simulated hardware first, the controller last).
NODES = ('sim_hardware', 'model_node', 'tension_allocator', 'pose_controller')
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
    env.pop('ROS_LOCALHOST_ONLY', None)  # deprecated in Jazzy; conflicts with the discovery range
    env.pop('ROS_STATIC_PEERS', None)
    env.pop('ROS_DISCOVERY_SERVER', None)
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

    The child runs in its own session (``start_new_session``), so a Ctrl-C in the terminal reaches only
    the launcher, which then stops the children in order.
    """

    def __init__(self, name: str, cmd: Sequence[str], env: Mapping[str, str] | None = None, *,
                 sink: OutputSink | None = _print_sink, keep_lines: int = 2000, cwd: str | None = None):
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
                                      start_new_session=True)
        self._reader = threading.Thread(target=self._read, name=f'output-{name}', daemon=True)
        self._reader.start()

    @property
    def pid(self) -> int:
        return self.popen.pid

    @property
    def returncode(self) -> int | None:
        return self.popen.poll()

    @property
    def running(self) -> bool:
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
        self._reader.join(timeout=2.0)


def stop_processes(processes: Iterable[ManagedProcess], sigint_timeout: float = 5.0,
                   sigterm_timeout: float = 3.0, kill_timeout: float = 3.0) -> dict:
    """Stop processes together: SIGINT to all, wait; SIGTERM to the rest, wait; SIGKILL to the rest.

    Returns
    -------
    dict
        ``name -> exit code``. Each process records the last signal it needed in ``stop_signal``
        (``None`` when it had already exited).
    """
    procs = list(processes)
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
        self._sink = sink

    def start(self, name: str, cmd: Sequence[str], env: Mapping[str, str] | None = None,
              **kwargs) -> ManagedProcess:
        if any(p.name == name for p in self.processes):
            raise ValueError(f'process name {name!r} already used in this group')
        kwargs.setdefault('sink', self._sink)
        proc = ManagedProcess(name, cmd, env, **kwargs)
        self.processes.append(proc)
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


def _loopback_works() -> bool:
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
        if not _loopback_works():
            return False, 'loopback does not answer in the new namespace'
    except OSError as exc:
        return False, f'cannot bring lo up in the new namespace: {exc}'
    return True, ''
