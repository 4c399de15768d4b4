#!/usr/bin/env python3
"""Mutation testing of ``rcdpr_ros/core/``, module by module (``make mutation``).

For each core module the driver lists every mutant that cosmic-ray's operators (a selection, see
``OPERATORS``) and the project's numpy operators (``mutation/operators.py``) can make, takes a seeded
sample of them (or all), and for each one writes the mutated module into a private copy of the source
tree and runs those of the module's fast offline tests that execute the mutated statement (per-test
line coverage from a first run; ``pytest -x -m "not ros"`` in a child forked from a process that
imported numpy, scipy, the solvers and pytest once). A mutant is
*killed* when a test fails (or the run exceeds its timeout), *survives* when every test passes.
Surviving mutants that are listed in ``mutation/equivalents.yaml`` (with the reason each one cannot
change any result) are counted apart. The working tree is never modified.

Output, one line per module::

    mutation MODULE: killed K of N (S survived, E listed as equivalent)

and ``build/mutation/<module>.json`` with every mutant (operator, line, diff, outcome). Exit status 0
unless the tests fail on the unmutated code (or a module named on the command line does not exist).

Environment (or the matching options):

* ``MUTATION_MODE``: ``sample`` (default, ``MUTATION_SAMPLE`` mutants per module, seeded by
  ``MUTATION_SEED``) or ``full`` (every mutant; for a release).
* ``MUTATION_MODULES``: comma-separated module names (default: every module of ``rcdpr_ros/core``).
* ``MUTATION_BUDGET``: wall-time budget per module in seconds (default 900 in sample mode, none in
  full mode); mutants beyond it are not run, and the line says so.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import os
import random
import re
import shutil
import signal
import sys
import tempfile
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import cosmic_ray.plugins
import yaml
from cosmic_ray.ast import ast_nodes, get_ast
from cosmic_ray.ast.ast_query import ASTQuery
from cosmic_ray.mutating import mutate_code

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
import operators as project_operators  # noqa: E402  (mutation/operators.py, beside this script)

ROOT = HERE.parent
CORE = ROOT / 'rcdpr_ros' / 'core'
EQUIVALENTS = HERE / 'equivalents.yaml'
OUT = ROOT / 'build' / 'mutation'
#: What the private copy of the tree needs to run the offline tests.
COPY = ('rcdpr_ros', 'tests', 'config', 'pytest.ini', 'setup.cfg', 'setup.py', 'package.xml', 'msg_docs')

# --------------------------------------------------------------------------------------------------
# which tests cover which module
# --------------------------------------------------------------------------------------------------
#: Fast offline test files per core module, the quickest killers first (pytest stops at the first
#: failure). A module not listed here (e.g. a new one after a split) gets every offline test file
#: that imports it, or, when none does, those that import a core module importing it.
TESTS = {
    # test_fast_paths: the robot-specialised WrenchKernel (its generated source) against wrench_jacobian
    # test_carriage_weight: the slider rows, bounds and hold command on inclined rails (gravity along them)
    'wrench': ['test_wrench.py', 'test_fast_paths.py', 'test_equality_status.py', 'test_core_oracles.py',
               'test_mutation_gaps_wrench_aws.py', 'test_kinematics.py', 'test_carriage_weight.py'],
    'aws': ['test_aws.py', 'test_core_oracles.py', 'test_mutation_gaps_wrench_aws.py', 'test_carriage_weight.py'],
    'kinematics': ['test_kinematics.py', 'test_mutation_gaps_kinematics.py', 'test_core_oracles.py', 'test_wrench.py'],
    'allocation': ['test_allocation.py', 'test_mutation_gaps_allocation.py', 'test_fast_paths.py',
                   'test_allocation_robot.py'],
    # allocation.py's backends since the restructure; the fakes of daqp/quadprog live in the gap tests
    'qp_backends': ['test_mutation_gaps_qp_backends.py', 'test_mutation_gaps_allocation.py', 'test_allocation.py',
                    'test_allocation_robot.py'],
    # control.py became estimation, pose_control and allocation_loop
    'estimation': ['test_mutation_gaps_control.py', 'test_control.py'],
    'pose_control': ['test_mutation_gaps_control.py', 'test_control.py', 'test_input_safety.py'],
    'allocation_loop': ['test_mutation_gaps_control.py', 'test_control.py', 'test_fast_paths.py',
                        'test_equality_status.py', 'test_input_safety.py', 'test_carriage_weight.py'],
    # the shared argument checks: direct tests first, then the typed-error tests of every module
    'argcheck': ['test_mutation_gaps_argcheck.py', 'test_bad_input_core.py', 'test_allocation.py'],
    'limits': ['test_input_safety.py'],
    'plausibility': ['test_input_safety.py'],
    'lie': ['test_lie.py', 'test_wrench.py'],
    'robot': ['test_robot.py', 'test_kinematics.py'],
    'errors': ['test_mutation_gaps_kinematics.py', 'test_bad_input_core.py'],
    'sim': ['test_sim_physics.py', 'test_sim_saturation.py'],
    'workspace': ['test_workspace.py'],
    'reconfiguration': ['test_reconfiguration.py'],
    'se3': ['test_spatial.py', 'test_wirex.py'],
    'spatial': ['test_spatial.py', 'test_wirex.py'],
    'spatial_statics': ['test_spatial.py', 'test_spatial_sim.py'],
    'spatial_sim': ['test_spatial_sim.py'],
    # only reached through the spatial CLI (plan, workspace, limits)
    'spatial_workspace': ['test_spatial_cli.py'],
    'wirex': ['test_wirex.py', 'test_spatial_cli.py'],
}

#: cosmic-ray core operators used. Left out: replacements that only make a type error on float code
#: (shifts, bitwise xor, modulo, floor division of arrays), ``is``/``in`` against ordering operators
#: (type errors), the unary ``+`` forms (``+x == x`` for numbers) and the argument-taking
#: ``VariableReplacer`` / ``VariableInserter``.
_ARITH = ('Add', 'Sub', 'Mul', 'Div', 'Pow')
_ORDER = ('Eq', 'NotEq', 'Lt', 'LtE', 'Gt', 'GtE')
OPERATORS = tuple(
    [f'core/ReplaceBinaryOperator_{a}_{b}' for a in _ARITH for b in _ARITH if a != b]
    + ['core/ReplaceBinaryOperator_BitAnd_BitOr', 'core/ReplaceBinaryOperator_BitOr_BitAnd']
    + [f'core/ReplaceComparisonOperator_{a}_{b}' for a in _ORDER for b in _ORDER if a != b]
    + ['core/ReplaceComparisonOperator_Is_IsNot', 'core/ReplaceComparisonOperator_IsNot_Is']
    + ['core/ReplaceUnaryOperator_Delete_USub', 'core/ReplaceUnaryOperator_Delete_Not',
       'core/ReplaceUnaryOperator_Delete_Invert', 'core/AddNot', 'core/ReplaceTrueWithFalse',
       'core/ReplaceFalseWithTrue', 'core/ReplaceAndWithOr', 'core/ReplaceOrWithAnd',
       'core/ReplaceBreakWithContinue', 'core/ReplaceContinueWithBreak', 'core/ExceptionReplacer',
       'core/NumberReplacer', 'core/RemoveDecorator', 'core/ZeroIterationForLoop']
    + [f'{project_operators.PROVIDER}/{name}' for name in project_operators.Provider()])


# --------------------------------------------------------------------------------------------------
# mutants
# --------------------------------------------------------------------------------------------------

@dataclass
class Mutant:
    module: str
    operator: str
    occurrence: int
    line: int
    column: int
    definition: str
    source_line: str
    span: tuple = (0, 0)            # lines of the enclosing statement (coverage lookup)
    diff: list = field(default_factory=list)
    outcome: str = 'not run'       # killed | timeout | survived | equivalent | incompetent | not run
    reason: str = ''               # why it is equivalent (from equivalents.yaml)
    seconds: float = 0.0

    @property
    def key(self) -> str:
        return f'{self.module}:{self.operator}:{self.occurrence}'


def _in_annotation(node) -> bool:
    """Whether ``node`` is inside a type annotation (never evaluated: ``from __future__ import
    annotations``), an f-string (message text only) or a docstring-like expression statement."""
    child, parent = node, node.parent
    while parent is not None:
        if parent.type == 'fstring':
            return True
        if parent.type == 'param' and getattr(parent, 'annotation', None) is child:
            return True
        if parent.type == 'tfpdef' and len(parent.children) > 2 and child is parent.children[2]:
            return True
        if parent.type == 'funcdef':
            kids = parent.children
            if '->' in [getattr(k, 'value', None) for k in kids]:
                i = [getattr(k, 'value', None) for k in kids].index('->')
                if kids[i + 1] is child:
                    return True
        if parent.type == 'annassign' and child is parent.children[1]:
            return True
        child, parent = parent, parent.parent
    return False


_STATEMENTS = {'simple_stmt', 'if_stmt', 'while_stmt', 'for_stmt', 'with_stmt', 'try_stmt', 'funcdef',
               'classdef', 'decorated', 'file_input', 'suite', 'async_stmt'}


def _statement_span(node) -> tuple:
    """First and last line of the statement (or compound-statement header part) holding ``node``."""
    n = node
    while n.parent is not None and n.parent.type not in _STATEMENTS:
        n = n.parent
    if n.parent is not None and n.parent.type == 'simple_stmt':
        n = n.parent
    first, (last, col) = n.start_pos[0], n.end_pos
    if col == 0 and last > first:
        last -= 1
    return first, last


def enumerate_mutants(module: str, path: Path, operator_names=OPERATORS) -> list:
    """Every mutant of one module, in a stable order (operator, then position). Mutants in type
    annotations and f-strings are left out."""
    source = path.read_text()
    lines = source.splitlines()
    module_ast = get_ast(source)
    nodes = list(ast_nodes(module_ast))
    out = []
    for name in operator_names:
        op = cosmic_ray.plugins.get_operator(name)()
        occurrence = -1
        for node in nodes:
            for start, _end in op.mutation_positions(node):
                occurrence += 1
                if _in_annotation(node):
                    continue
                definition = ASTQuery(node).get_definition_name() or '<module>'
                out.append(Mutant(module=module, operator=name, occurrence=occurrence, line=start[0],
                                  column=start[1], definition=str(definition),
                                  source_line=lines[start[0] - 1].strip() if start[0] <= len(lines) else '',
                                  span=_statement_span(node)))
    return out


def mutated_source(path: Path, mutant: Mutant) -> str | None:
    op = cosmic_ray.plugins.get_operator(mutant.operator)()
    return mutate_code(path.read_text(), op, mutant.occurrence)


def _diff(original: str, mutated: str) -> list:
    import difflib
    return [ln for ln in difflib.unified_diff(original.splitlines(), mutated.splitlines(), lineterm='', n=0)
            if ln[:1] in '+-' and not ln.startswith(('+++', '---'))]


# --------------------------------------------------------------------------------------------------
# equivalents
# --------------------------------------------------------------------------------------------------

def load_equivalents(path: Path = EQUIVALENTS) -> list:
    """Entries ``{module, operator, line, reason[, definition]}``; ``line`` is the stripped source
    line of the mutation (robust to code moving). ``module`` may be ``'*'`` (code moved between
    modules keeps its entries)."""
    if not path.is_file():
        return []
    data = yaml.safe_load(path.read_text()) or []
    entries = []
    for k, e in enumerate(data):
        for key in ('module', 'operator', 'line', 'reason'):
            if not e.get(key):
                raise SystemExit(f'{path.name}[{k}]: missing {key!r}')
        entries.append(e)
    return entries


def equivalent_reason(mutant: Mutant, entries: list) -> str:
    for e in entries:
        if e['module'] not in ('*', mutant.module):
            continue
        op = e['operator'] if '/' in e['operator'] else f"core/{e['operator']}"
        if op != mutant.operator or e['line'].strip() != mutant.source_line:
            continue
        if e.get('definition') and e['definition'] != mutant.definition:
            continue
        if 'column' in e and int(e['column']) != mutant.column:
            continue
        return str(e['reason']).strip()
    return ''


# --------------------------------------------------------------------------------------------------
# running tests: a fork server (numpy, scipy, the solvers and pytest imported once, never the
# package under test) and per-test line coverage, so each mutant runs only the tests that execute it
# --------------------------------------------------------------------------------------------------

PRELOAD = ('numpy', 'scipy', 'scipy.linalg', 'scipy.optimize', 'scipy.spatial', 'scipy.sparse', 'yaml',
           'daqp', 'quadprog', 'osqp', 'qpsolvers', 'pytest', 'hypothesis', 'coverage', 'matplotlib')


def preload() -> None:
    """Import the heavy third-party modules in the parent; children forked from it share them."""
    import importlib
    for name in PRELOAD:
        try:
            importlib.import_module(name)
        except Exception:  # noqa: BLE001 - optional: the child imports what it needs anyway
            pass
    if any(m == 'rcdpr_ros' or m.startswith('rcdpr_ros.') for m in sys.modules):
        raise SystemExit('mutation: rcdpr_ros was imported by the driver; the mutants would not be seen')


class _NodeContexts:
    """pytest plugin: one coverage context per test (its node id); import time stays ``''``."""

    def __init__(self, cov):
        self.cov = cov

    def pytest_runtest_protocol(self, item, nextitem):  # noqa: ARG002
        self.cov.switch_context(item.nodeid)

    def pytest_runtest_logfinish(self, nodeid, location):  # noqa: ARG002
        self.cov.switch_context('')


def _child(workdir: Path, env: dict, args: list, coverage_of: Path | None, coverage_out: Path | None) -> None:
    os.setpgid(0, 0)
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 1)
    os.dup2(devnull, 2)
    os.chdir(workdir)
    os.environ.update(env)
    sys.dont_write_bytecode = True
    sys.path.insert(0, str(workdir))
    import pytest
    plugins, cov = [], None
    if coverage_of is not None:
        import coverage
        cov = coverage.Coverage(data_file=None, include=[str(coverage_of)], branch=False)
        cov.start()
        plugins.append(_NodeContexts(cov))
    code = int(pytest.main(args, plugins=plugins))
    if cov is not None:
        cov.stop()
        data = cov.get_data()
        lines = {}
        for fname in data.measured_files():
            for line, ctxs in data.contexts_by_lineno(fname).items():
                lines.setdefault(line, set()).update(ctxs)
        coverage_out.write_text(json.dumps({str(k): sorted(v) for k, v in lines.items()}))
    sys.stdout.flush()
    os._exit(code)


def run_tests(workdir: Path, env: dict, args: list, timeout: float, coverage_of: Path | None = None,
              coverage_out: Path | None = None) -> str:
    """Run pytest with ``args`` in a forked child; ``'passed'``, ``'failed'`` or ``'timeout'``."""
    pid = os.fork()
    if pid == 0:
        try:
            _child(workdir, env, args, coverage_of, coverage_out)
        finally:
            os._exit(3)
    deadline = time.monotonic() + timeout
    try:
        while True:
            done, status = os.waitpid(pid, os.WNOHANG)
            if done:
                return 'passed' if os.waitstatus_to_exitcode(status) == 0 else 'failed'
            if time.monotonic() > deadline:
                _stop_group(pid)
                return 'timeout'
            time.sleep(0.01)
    except BaseException:   # interrupted (Ctrl-C, SIGTERM): end the run we started, then go
        _stop_group(pid)
        raise


def _stop_group(pid: int) -> None:
    """End a test run we forked (its own process group): SIGINT, SIGTERM, then SIGKILL."""
    for sig, wait in ((signal.SIGINT, 3.0), (signal.SIGTERM, 3.0), (signal.SIGKILL, 10.0)):
        try:
            os.killpg(pid, sig)
        except ProcessLookupError:
            pass
        end = time.monotonic() + wait
        while time.monotonic() < end:
            done, _ = os.waitpid(pid, os.WNOHANG)
            if done:
                return
            time.sleep(0.02)


def _imports(path: Path) -> set:
    """Core modules imported by one core module (``from .x import``, ``from . import x``)."""
    text = path.read_text()
    mods = set(re.findall(r'^\s*from \.(\w+) import', text, re.M))
    for group in re.findall(r'^\s*from \. import ([\w, ]+)', text, re.M):
        mods |= {m.strip() for m in group.split(',')}
    return mods


def tests_for(module: str, root: Path = ROOT) -> list:
    """Test files for one module (see ``TESTS``), only those that exist."""
    tests_dir = root / 'tests'
    if module in TESTS:
        files = [f for f in TESTS[module] if (tests_dir / f).is_file()]
        if files:
            return files
    pattern = re.compile(rf'rcdpr_ros\.core\.{module}\b|rcdpr_ros\.core import [^\n]*\b{module}\b')
    files = sorted(p.name for p in tests_dir.glob('test_*.py')
                   if pattern.search(p.read_text()) and not p.name.startswith('test_ros_'))
    if files:
        return files
    importers = [p.stem for p in (root / 'rcdpr_ros' / 'core').glob('*.py') if module in _imports(p)]
    return sorted({f for imp in importers if imp != module for f in tests_for(imp, root)})


def _wirex_dir() -> Path | None:
    """The shared WireX designs as ``core.wirex.wirex_search_dir`` finds them from this tree (without
    importing the package): ``$RCDPR_WIREX_DIR``, else ``shared/robots/wirex`` beside an ancestor."""
    if os.environ.get('RCDPR_WIREX_DIR'):
        return Path(os.environ['RCDPR_WIREX_DIR'])
    for parent in ROOT.parents:
        cand = parent / 'shared' / 'robots' / 'wirex'
        if cand.is_dir():
            return cand
    return None


def make_copy(dest: Path) -> None:
    for name in COPY:
        src = ROOT / name
        if src.is_dir():
            shutil.copytree(src, dest / name, ignore=shutil.ignore_patterns('__pycache__', '*.pyc'))
        elif src.is_file():
            shutil.copy2(src, dest / name)


# --------------------------------------------------------------------------------------------------
# main
# --------------------------------------------------------------------------------------------------

def select(mutants: list, mode: str, sample: int, seed: int, module: str) -> list:
    """The mutants to run, in a seeded random order: a run cut short by its time budget has still run
    a uniform sample (mutants are listed operator by operator)."""
    rng = random.Random(f'{seed}:{module}')
    count = len(mutants) if mode == 'full' else min(sample, len(mutants))
    return [mutants[i] for i in rng.sample(range(len(mutants)), count)]


def _previous_kills(module: str, args, source_hash: str) -> dict:
    """Outcomes of mutants killed by the last run of this module (same source, mode, sample and seed):
    adding tests cannot make them survive, so ``--resume`` runs only the others again."""
    path = OUT / f'{module}.json'
    try:
        old = json.loads(path.read_text())
    except (OSError, ValueError):
        return {}
    if (old.get('source_sha1'), old.get('mode'), old.get('seed'), old.get('sample')) != \
            (source_hash, args.mode, args.seed, args.sample):
        return {}
    return {m['key']: (m['outcome'], m['diff'], m['seconds']) for m in old.get('mutants', [])
            if m['outcome'] in ('killed', 'timeout')}


def self_check() -> None:
    """Every project operator turns its examples into the expected code."""
    for name in project_operators.Provider():
        op_cls = project_operators.Provider()[name]
        for ex in op_cls.examples():
            got = mutate_code(ex.pre_mutation_code, op_cls(**ex.operator_args), ex.occurrence)
            if got != ex.post_mutation_code:
                raise SystemExit(f'operator {name}: {ex.pre_mutation_code!r} -> {got!r}, '
                                 f'expected {ex.post_mutation_code!r}')


def _selected_tests(mutant: Mutant, lines: dict, order: dict) -> list | None:
    """Node ids of the tests that execute the mutant's statement, in collection order; ``None`` when
    it runs at import time (every test then); ``[]`` when no test executes it."""
    ctxs = set()
    for line in range(mutant.span[0], mutant.span[1] + 1):
        ctxs.update(lines.get(str(line), ()))
    if '' in ctxs:
        return None
    return sorted(ctxs, key=lambda c: order.get(c, len(order)))


def run_module(module: str, args, entries: list, workdir: Path, env: dict) -> dict:
    path = workdir / 'rcdpr_ros' / 'core' / f'{module}.py'
    original = path.read_text()
    tests = tests_for(module, workdir)
    base = ['-x', '-q', '-p', 'no:cacheprovider', '-p', 'no:randomly', '-m', 'not ros', '-o', 'addopts=',
            '--timeout', '120']
    cover = OUT / f'{module}.coverage.json'
    t0 = time.perf_counter()
    status = run_tests(workdir, env, base + [f'tests/{t}' for t in tests], timeout=1800, coverage_of=path,
                       coverage_out=cover)
    baseline = time.perf_counter() - t0
    if status != 'passed' or not cover.is_file():
        print(f'mutation {module}: the tests fail on the unmutated code ({" ".join(tests)}): run '
              f'pytest {" ".join("tests/" + t for t in tests)}')
        return {'module': module, 'error': 'baseline failed', 'tests': tests}
    lines = json.loads(cover.read_text())
    if not lines:
        print(f'mutation {module}: no line of {path} ran: the tests did not import the private copy')
        return {'module': module, 'error': 'copy not imported', 'tests': tests}
    order = {}
    for ctxs in lines.values():
        for c in ctxs:
            order.setdefault(c, None)
    file_rank = {f'tests/{t}': k for k, t in enumerate(tests)}
    ordered = sorted((c for c in order if c), key=lambda c: (file_rank.get(c.split('::')[0], 99), c))
    order = {c: k for k, c in enumerate(ordered)}
    timeout = max(30.0, 3.0 * baseline + 20.0)
    everything = enumerate_mutants(module, path)
    chosen = select(everything, args.mode, args.sample, args.seed, module)
    source_hash = hashlib.sha1(original.encode()).hexdigest()
    previous = _previous_kills(module, args, source_hash) if args.resume else {}
    budget = args.budget
    start = time.perf_counter()
    for k, mutant in enumerate(chosen):
        if budget and time.perf_counter() - start > budget:
            break
        if mutant.key in previous:   # killed before, by tests that are all still there
            mutant.outcome, mutant.diff, mutant.seconds = previous[mutant.key]
            continue
        code = mutated_source(path, mutant)
        if code is None:
            mutant.outcome = 'incompetent'
            continue
        mutant.diff = _diff(original, code)
        try:
            compile(code, str(path), 'exec')
        except SyntaxError:
            mutant.outcome = 'incompetent'
            continue
        selected = _selected_tests(mutant, lines, order)
        t1 = time.perf_counter()
        if selected == []:
            status = 'passed'            # no test executes this statement
            mutant.reason = 'not executed by any selected test'
        else:
            path.write_text(code)
            try:
                status = run_tests(workdir, env, base + (selected if selected else [f'tests/{t}' for t in tests]),
                                   timeout)
            finally:
                path.write_text(original)
        mutant.seconds = round(time.perf_counter() - t1, 3)
        if status == 'passed':
            why = equivalent_reason(mutant, entries)
            if why:
                mutant.outcome, mutant.reason = 'equivalent', why
            else:
                mutant.outcome = 'survived'
        else:
            mutant.outcome = 'timeout' if status == 'timeout' else 'killed'
        if args.verbose:
            print(f'  [{k + 1}/{len(chosen)}] {mutant.outcome:10s} {mutant.operator} line {mutant.line}: '
                  f'{mutant.source_line[:80]}', flush=True)
    done = [m for m in chosen if m.outcome not in ('not run', 'incompetent')]
    killed = sum(m.outcome in ('killed', 'timeout') for m in done)
    survived = sum(m.outcome == 'survived' for m in done)
    equivalent = sum(m.outcome == 'equivalent' for m in done)
    not_run = sum(m.outcome == 'not run' for m in chosen)
    line = f'mutation {module}: killed {killed} of {len(done)} ({survived} survived, {equivalent} listed as equivalent)'
    if not_run:
        line += f' [budget reached: {not_run} sampled mutants not run]'
    print(line, flush=True)
    for m in done:
        if m.outcome == 'survived':
            print(f'  survived: {m.operator} line {m.line} ({m.definition}): {" | ".join(m.diff)[:200]}')
    return {'module': module, 'source_sha1': source_hash, 'mode': args.mode, 'seed': args.seed,
            'sample': args.sample, 'mutants_total': len(everything), 'run': len(done), 'killed': killed,
            'survived': survived, 'equivalent': equivalent, 'not_run': not_run, 'tests': tests,
            'baseline_seconds': round(baseline, 2), 'seconds': round(time.perf_counter() - start, 1),
            'summary': line, 'mutants': [asdict(m) | {'key': m.key} for m in chosen]}


def _mutated_line(m: dict) -> str:
    """The mutated source line(s) of a stored mutant, for a report."""
    return ' / '.join(d[1:].strip() for d in m['diff'] if d.startswith('+'))[:140]


def report_table(modules: list) -> str:
    """Markdown table of the last run of each module: sample, kills, survivors, equivalents, scores."""
    seen, left = [], []
    rows = ['| module | mutants (all) | sample (seed) | run | killed | survived | equivalent | raw score | '
            'non-equivalent score |',
            '| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |']
    for module in modules:
        path = OUT / f'{module}.json'
        if not path.is_file():
            continue
        r = json.loads(path.read_text())
        if 'error' in r:
            rows.append(f"| {module} | | | | | | | {r['error']} | |")
            continue
        # survivors judged against today's equivalents.yaml (an entry added after the run counts)
        entries = load_equivalents()
        eq = 0
        for m in r['mutants']:
            if m['outcome'] in ('survived', 'equivalent'):
                fields = {k: m[k] for k in ('module', 'operator', 'occurrence', 'line', 'column', 'definition',
                                             'source_line')}
                eq += bool(equivalent_reason(Mutant(**fields), entries))
                why = equivalent_reason(Mutant(**fields), entries)
                if why:
                    seen.append(f"* `{module}` line {m['line']}, {m['operator'].split('/')[-1]}: "
                                f"`{_mutated_line(m)}`. {why}")
                elif m['outcome'] in ('survived', 'equivalent'):
                    left.append(f"* `{module}` line {m['line']}, {m['operator'].split('/')[-1]}: "
                                f"`{_mutated_line(m)}`"
                                + (f" ({m['reason']})" if m.get('reason') else ''))
        run, killed = r['run'], r['killed']
        r['survived'] = run - killed - eq
        raw = f'{100.0 * killed / run:.0f} %' if run else '-'
        neq = f'{100.0 * killed / (run - eq):.0f} %' if run - eq else '-'
        drawn = 'all' if r['mode'] == 'full' else f"{min(r['sample'], r['mutants_total'])} ({r['seed']})"
        if r.get('not_run'):
            drawn += f", {r['not_run']} not reached"
        rows.append(f"| {module} | {r['mutants_total']} | {drawn} | {run} | {killed} | {r['survived']} | {eq} | {raw} "
                    f"| {neq} |")
    out = '\n'.join(rows)
    if seen:
        out += '\n\nEquivalent survivors in these runs:\n\n' + '\n'.join(seen)
    if left:
        out += '\n\nSurvivors (missing tests):\n\n' + '\n'.join(left)
    return out


def main(argv=None) -> int:
    env_mode = os.environ.get('MUTATION_MODE', 'sample')
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('modules', nargs='*', help='core modules (default: MUTATION_MODULES or all)')
    parser.add_argument('--mode', choices=('sample', 'full'), default=env_mode)
    parser.add_argument('--sample', type=int, default=int(os.environ.get('MUTATION_SAMPLE', '100')))
    parser.add_argument('--seed', type=int, default=int(os.environ.get('MUTATION_SEED', '12')))
    parser.add_argument('--budget', type=float, default=None, help='seconds per module')
    parser.add_argument('--list', action='store_true', help='count the mutants per module and stop')
    parser.add_argument('--self-check', action='store_true', help='check the project operators and stop')
    parser.add_argument('--resume', action='store_true',
                        help='keep the kills of the last run of the same sample (build/mutation/MODULE.json); '
                             'run only its survivors and the mutants it did not reach')
    parser.add_argument('--report', action='store_true',
                        help='print a markdown table of the last run of each module (build/mutation) and stop')
    parser.add_argument('-v', '--verbose', action='store_true')
    args = parser.parse_args(argv)
    if args.budget is None:
        default = '900' if args.mode == 'sample' else '0'
        args.budget = float(os.environ.get('MUTATION_BUDGET', default)) or None
    for var in ('OMP_NUM_THREADS', 'OPENBLAS_NUM_THREADS', 'MKL_NUM_THREADS'):
        os.environ.setdefault(var, '1')     # before numpy is imported: forked children share it
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))   # clean up the copy and the test run
    project_operators.register()
    self_check()
    if args.self_check:
        print('mutation operators: examples ok')
        return 0
    available = sorted(p.stem for p in CORE.glob('*.py') if p.stem != '__init__')
    wanted = args.modules or [m for m in os.environ.get('MUTATION_MODULES', '').split(',') if m] or available
    unknown = [m for m in wanted if m not in available]
    if unknown:
        print(f'mutation: unknown core module(s) {unknown}; known: {available}', file=sys.stderr)
        return 2
    if args.report:
        print(report_table(wanted))
        return 0
    if args.list:
        for m in wanted:
            print(f'mutation {m}: {len(enumerate_mutants(m, CORE / f"{m}.py"))} mutants, tests {tests_for(m)}')
        return 0
    entries = load_equivalents()
    OUT.mkdir(parents=True, exist_ok=True)
    preload()
    failed = False
    with tempfile.TemporaryDirectory(prefix='rcdpr-mutation-') as tmp:
        workdir = Path(tmp)
        make_copy(workdir)
        env = {'PYTHONPATH': str(workdir), 'PYTHONDONTWRITEBYTECODE': '1'}
        wirex = _wirex_dir()
        if wirex is not None:   # the copy is not beside shared/: point the WireX tests at the designs
            env['RCDPR_WIREX_DIR'] = str(wirex)
        for module in wanted:
            report = run_module(module, args, entries, workdir, env)
            failed |= 'error' in report
            (OUT / f'{module}.json').write_text(json.dumps(report, indent=1))
    return 1 if failed else 0


if __name__ == '__main__':
    sys.exit(main())
