"""``--engine dask``: the sweep's chunks on a Dask cluster started with Dask's own CLI on 127.0.0.1.

One scheduler and two single-threaded workers (``dask scheduler`` / ``dask worker --no-nanny``, separate
processes, bounded in time and stopped by PID at the end). The CLI run through ``--scheduler`` and a
library run during which one worker is killed mid-sweep both give exactly the local map.
"""
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from rcdpr_ros.cli import main as cli_main
from rcdpr_ros.commands.workspace import dask_runner
from rcdpr_ros.core.errors import RcdprError
from rcdpr_ros.core.robot import load_robot
from rcdpr_ros.core.workspace import WorkspaceMap, sweep_workspace, workspace_grid

pytestmark = pytest.mark.timeout(300)

DASK = str(Path(sys.executable).with_name('dask'))


def stop(proc: subprocess.Popen) -> None:
    """SIGINT, then SIGTERM, then SIGKILL, each with a timeout (by PID, only our own processes)."""
    for sig, wait in ((signal.SIGINT, 10), (signal.SIGTERM, 5), (signal.SIGKILL, 5)):
        if proc.poll() is not None:
            return
        proc.send_signal(sig)
        try:
            proc.wait(wait)
        except subprocess.TimeoutExpired:
            continue


@pytest.fixture(scope='module')
def cluster(tmp_path_factory):
    tmp = tmp_path_factory.mktemp('dask')
    sched_file = tmp / 'scheduler.json'
    env = dict(os.environ, DASK_DISTRIBUTED__WORKER__DAEMON='False', OMP_NUM_THREADS='1',
               OPENBLAS_NUM_THREADS='1')
    procs = []
    log = (tmp / 'scheduler.log').open('w')
    procs.append(subprocess.Popen([DASK, 'scheduler', '--host', '127.0.0.1', '--port', '0', '--no-dashboard',
                                   '--scheduler-file', str(sched_file)], stdout=log, stderr=subprocess.STDOUT,
                                  env=env))
    try:
        deadline = time.monotonic() + 60
        while not sched_file.exists() or not sched_file.read_text().strip():
            assert time.monotonic() < deadline, 'dask scheduler did not start'
            assert procs[0].poll() is None, 'dask scheduler exited'
            time.sleep(0.2)
        time.sleep(0.2)
        address = json.loads(sched_file.read_text())['address']
        assert address.startswith('tcp://127.0.0.1:')
        workers = []
        for k in range(2):
            wlog = (tmp / f'worker{k}.log').open('w')
            w = subprocess.Popen([DASK, 'worker', address, '--no-nanny', '--nthreads', '1', '--host', '127.0.0.1',
                                  '--no-dashboard', '--death-timeout', '60', '--name', f'w{k}'],
                                 stdout=wlog, stderr=subprocess.STDOUT, env=env)
            procs.append(w)
            workers.append(w)
        from distributed import Client
        with Client(address, timeout=60) as client:
            client.wait_for_workers(2, timeout=90)
        yield address, workers
    finally:
        for p in reversed(procs):
            stop(p)


def test_cli_engine_dask_on_a_scheduler_writes_the_local_map(cluster, tmp_path):
    address, _ = cluster
    local_dir, dask_dir = tmp_path / 'local', tmp_path / 'dask'
    common = ['workspace', 'lab_4prpr', '--grid', '15', '15', '--orientations', '-0.2', '0.2', '--no-plots',
              '--quiet', '--json']
    assert cli_main(common + ['--out', str(local_dir)]) == 0
    assert cli_main(common + ['--out', str(dask_dir), '--engine', 'dask', '--scheduler', address]) == 0
    a = WorkspaceMap.load(local_dir / 'workspace_fixed.npz')
    b = WorkspaceMap.load(dask_dir / 'workspace_fixed.npz')
    assert a.evaluated.sum() > 0
    np.testing.assert_array_equal(a.margin, b.margin)
    np.testing.assert_array_equal(a.status, b.status)
    assert (local_dir / 'workspace_fixed.csv').read_text() == (dask_dir / 'workspace_fixed.csv').read_text()


def test_sweep_completes_identically_when_a_worker_dies_mid_run(cluster):
    address, workers = cluster
    robot = load_robot('lab_4prpr')
    grid = workspace_grid(robot, 31, 31, (-0.2, 0.0, 0.2))
    local = sweep_workspace(robot, grid, chunk=96)
    seen = []
    victim = workers[1]

    def progress(done, total):
        seen.append(done)
        if len(seen) == 3:          # a few chunks in: kill one worker while it holds chunks in flight
            victim.send_signal(signal.SIGKILL)
            victim.wait(10)

    remote = sweep_workspace(robot, grid, chunk=96, progress=progress,
                             runner=dask_runner(address, in_flight=8))
    assert victim.poll() is not None, 'the worker was not killed during the sweep'
    assert len(seen) == -(-grid.poses().reshape(-1, 3).shape[0] // 96) and seen[-1] == local.status.size
    np.testing.assert_array_equal(local.margin, remote.margin)
    np.testing.assert_array_equal(local.status, remote.status)
    np.testing.assert_array_equal(local.sliders, remote.sliders)
    assert local.evaluations == remote.evaluations


def test_unreachable_scheduler_is_a_clear_error():
    robot = load_robot('paper_4rpr')
    grid = workspace_grid(robot, 3, 3)
    with pytest.raises(RcdprError, match='scheduler'):
        sweep_workspace(robot, grid, runner=dask_runner('tcp://127.0.0.1:9', connect_timeout=2.0))
