"""Shared pieces of the benchmarks: timing loops, percentiles, ratios and the one ``--json`` schema.

Every benchmark that uses this module prints one JSON object of the form (``benchmarks/README.md``)::

    {"benchmark": str, "schema": 1, "load": {...}, "python": str, "numpy": str,
     "rows": [{"case": str, "method": str, "role": "project" | "baseline" | "limit",
               "unit": "us" | "poses/s", "p50": float, "p99": float, "max": float, "samples": int,
               "ratio": {"<baseline method>": float, ...}, ...extra fields}],
     "goals": [{"name": str, "value": float, "goal": float, "met": bool}]}

``p50``/``p99``/``max`` are times per call (us) for latency rows and rates for throughput rows
(``unit`` says which); ``ratio`` is the project's speed over the named baseline's, timed in the same
run (> 1: the project is faster).
"""
from __future__ import annotations

import contextlib
import gc
import os
import platform
import time
from typing import Callable, Sequence

import numpy as np

SCHEMA_VERSION = 1


def load_info() -> dict:
    """What else ran on the machine: load averages and core count (the numbers are only as quiet as this)."""
    try:
        one, five, fifteen = os.getloadavg()
    except OSError:  # pragma: no cover - not on Linux
        one = five = fifteen = float('nan')
    return {'loadavg_1m': one, 'loadavg_5m': five, 'loadavg_15m': fifteen, 'cpus': os.cpu_count()}


def header(name: str) -> dict:
    """The fixed top-level fields of a benchmark's JSON object."""
    return {'benchmark': name, 'schema': SCHEMA_VERSION, 'load': load_info(), 'python': platform.python_version(),
            'numpy': np.__version__, 'rows': [], 'goals': []}


def one_blas_thread() -> contextlib.AbstractContextManager:
    """A context that pins BLAS libraries to one thread (``threadpoolctl``, when installed: it also reaches
    libraries loaded before the ``*_NUM_THREADS`` variables took effect); else a context that does nothing."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - not a dependency
        return contextlib.nullcontext()
    return threadpool_limits(limits=1)


def time_calls(fn: Callable[[int], object], n: int, *, warmup: int = 50, budget_s: float = 20.0) -> np.ndarray:
    """Wall time of ``n`` calls ``fn(i)`` (s each), garbage collector off, after ``warmup`` untimed calls.

    Stops early (fewer samples) when ``budget_s`` is spent, so a busy machine cannot stretch a run.
    """
    for i in range(warmup):
        fn(i)
    out = np.empty(n)
    clock = time.perf_counter
    enabled = gc.isenabled()
    gc.disable()
    try:
        stop = clock() + budget_s
        k = 0
        for k in range(n):
            t0 = clock()
            fn(k)
            out[k] = clock() - t0
            if out[k] + t0 > stop:
                k += 1
                break
        else:
            k = n
    finally:
        if enabled:
            gc.enable()
    return out[:k]


#: Seconds to the unit of a percentile table.
TIME_UNITS = {'s': 1.0, 'ms': 1e3, 'us': 1e6}


def percentiles(seconds: Sequence[float], *, unit: str = 'us', suffixed: bool = False) -> dict:
    """p50 / p99 / max of times (s) in ``unit`` (``'us'``, ``'ms'`` or ``'s'``): the benchmarks' one
    percentile routine.

    Keys are ``p50``, ``p99``, ``max``, or with ``suffixed`` ``p50_us``, ``p99_us``, ``max_us`` (the
    unit appended: the layout of ``bench_allocation``, ``bench_aws`` and ``bench_spatial``).
    """
    t = np.asarray(seconds, dtype=float) * TIME_UNITS[unit]
    tail = f'_{unit}' if suffixed else ''
    return {f'p50{tail}': float(np.percentile(t, 50)), f'p99{tail}': float(np.percentile(t, 99)),
            f'max{tail}': float(t.max())}


def latency_row(case: str, method: str, role: str, seconds: np.ndarray, **extra) -> dict:
    """A latency row (us): p50 / p99 / max of the samples."""
    row = {'case': case, 'method': method, 'role': role, 'unit': 'us', **percentiles(seconds),
           'samples': int(np.size(seconds)), 'ratio': {}}
    row.update(extra)
    return row


def rate_row(case: str, method: str, role: str, items: int, seconds: Sequence[float], **extra) -> dict:
    """A throughput row (items/s) from repeated runs of ``items`` each: p50 of the rate, p99 the slow end
    (1st percentile of the rate), max the best run."""
    rates = items / np.asarray(seconds, dtype=float)
    row = {'case': case, 'method': method, 'role': role, 'unit': 'poses/s', 'p50': float(np.percentile(rates, 50)),
           'p99': float(np.percentile(rates, 1)), 'max': float(rates.max()), 'samples': int(rates.size),
           'ratio': {}}
    row.update(extra)
    return row


def add_ratios(rows: list, project: str, baselines: Sequence[str]) -> None:
    """Fill ``ratio`` of the ``project`` row of every case: its speed over each baseline's (p50)."""
    by_case: dict = {}
    for r in rows:
        by_case.setdefault(r['case'], {})[r['method']] = r
    for methods in by_case.values():
        p = methods.get(project)
        if p is None:
            continue
        for b in baselines:
            q = methods.get(b)
            if q is None:
                continue
            if p['unit'] == 'us':
                p['ratio'][b] = q['p50'] / p['p50']
            else:
                p['ratio'][b] = p['p50'] / q['p50']


def goal(name: str, value: float, target: float, *, at_most: bool) -> dict:
    """A goal entry: ``met`` when ``value <= target`` (``at_most``) or ``>= target``."""
    return {'name': name, 'value': float(value), 'goal': float(target),
            'met': bool(value <= target if at_most else value >= target)}


def print_rows(rows: list) -> None:
    """The human-readable table of a benchmark's rows."""
    print(f'{"case":<30} {"method":<22} {"role":<8} {"p50":>11} {"p99":>11} {"max":>11}  unit     ratios')
    for r in rows:
        ratios = ', '.join(f'{v:.2f}x {k}' for k, v in r['ratio'].items())
        print(f'{r["case"]:<30} {r["method"]:<22} {r["role"]:<8} {r["p50"]:>11.4g} {r["p99"]:>11.4g} '
              f'{r["max"]:>11.4g}  {r["unit"]:<8} {ratios}')


def print_goals(goals: list) -> None:
    for g in goals:
        print(f'goal {g["name"]}: {g["value"]:.4g} (goal {g["goal"]:.4g}) {"met" if g["met"] else "MISSED"}')


def numpy_hyperplane_margin(generators: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """Capacity margin of the zero wrench by hyperplane shifting in plain vectorised numpy (the reference a
    user would write): every pair of generators spans a facet normal ``c = w_a x w_b``; the facet's
    distance is ``(sum_k r_k |c . w_k| - |c . q|) / |c|`` with ``q`` the zonotope centre and ``r`` the
    half ranges; the margin is the smallest over the pairs.

    Parameters
    ----------
    generators : ndarray (P, 3, m)
    lower, upper : ndarray (m,) or (P, m)

    Returns
    -------
    ndarray (P,)
        ``-inf`` where an interval is empty or no pair spans a facet.
    """
    W = np.swapaxes(generators, 1, 2)                       # (P, m, 3)
    P, m = W.shape[:2]
    lo = np.broadcast_to(lower, (P, m))
    hi = np.broadcast_to(upper, (P, m))
    empty = np.any(lo > hi, axis=-1)
    with np.errstate(invalid='ignore'):
        r, mid = 0.5 * (hi - lo), 0.5 * (hi + lo)
    r = np.where(empty[:, None], 0.0, r)
    mid = np.where(empty[:, None], 0.0, mid)
    q = np.einsum('pkx,pk->px', W, mid)
    ia, ib = np.triu_indices(m, 1)
    c = np.cross(W[:, ia], W[:, ib])                        # (P, pairs, 3)
    sup = np.einsum('pqk,pk->pq', np.abs(np.einsum('pqx,pkx->pqk', c, W)), r)
    off = np.abs(np.einsum('pqx,px->pq', c, q))
    norm = np.sqrt(np.einsum('pqx,pqx->pq', c, c))
    scale = np.einsum('pkx,pkx,pk->p', W, W, r * r)[:, None] / m
    valid = norm > 1e-10 * np.maximum(scale, 1e-300)
    with np.errstate(invalid='ignore', divide='ignore'):
        margin = np.where(valid, (sup - off) / norm, np.inf).min(axis=-1)
    return np.where(np.isinf(margin) | empty, -np.inf, margin)
