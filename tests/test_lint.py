"""Code style: flake8 (setup.cfg [flake8]) is clean and every public module, class and function has a docstring."""
import pathlib
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]


def run(*args: str) -> subprocess.CompletedProcess:
    """Run `python -m <args>` with this interpreter from the repository root; capture stdout and stderr."""
    return subprocess.run([sys.executable, '-m', *args], cwd=ROOT, capture_output=True, text=True, timeout=300)


def test_flake8_finds_nothing():
    """flake8 over the package, the tests, the benchmarks, the launch files and setup.py exits 0."""
    out = run('flake8', 'rcdpr_ros', 'tests', 'benchmarks', 'launch', 'setup.py')
    assert out.returncode == 0, out.stdout + out.stderr


def test_public_modules_classes_and_functions_have_docstrings():
    """pydocstyle D100-D104: no public module, class, method, function or package of rcdpr_ros lacks a docstring."""
    out = run('pydocstyle', '--select=D100,D101,D102,D103,D104', 'rcdpr_ros')
    assert out.returncode == 0, out.stdout + out.stderr
