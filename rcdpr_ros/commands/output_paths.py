"""Output paths of the ``rcdpr`` commands, checked before the work starts.

A command that computes for minutes and then fails to write its result wastes the run: every command
with ``--out`` checks it first and stops with exit code 2 and a one-line reason naming the path
(:class:`~rcdpr_ros.core.errors.InputError`, reported by :mod:`rcdpr_ros.cli`), never a traceback.
Nothing is created here; the writers create missing folders.
"""
from __future__ import annotations

import os
from pathlib import Path

from ..core.errors import InputError

__all__ = ['check_output_dir', 'check_output_file']


def _creatable(path: Path, option: str) -> None:
    """The nearest existing ancestor of ``path`` is a folder we may write in."""
    parent = path
    while not parent.exists():
        if parent.is_symlink():
            raise InputError(f'{option}: {str(path)!r}: {str(parent)!r} is a dangling symbolic link')
        if parent.parent == parent:
            break
        parent = parent.parent
    if not parent.is_dir():
        raise InputError(f'{option}: {str(path)!r} cannot be created: {str(parent)!r} is not a folder')
    if not os.access(parent, os.W_OK | os.X_OK):
        raise InputError(f'{option}: {str(path)!r} cannot be created: no write permission in {str(parent)!r}')


def check_output_dir(value: str | os.PathLike, option: str = '--out') -> Path:
    """``value`` as an output folder: an existing writable folder, or one that can be created.

    Raises
    ------
    InputError
        Empty, an existing file, or below a file or a folder without write permission.
    """
    if not str(value).strip():
        raise InputError(f'{option}: empty output folder')
    path = Path(value)
    if path.exists():
        if not path.is_dir():
            raise InputError(f'{option}: {str(path)!r} exists and is not a folder')
        if not os.access(path, os.W_OK | os.X_OK):
            raise InputError(f'{option}: no write permission in the output folder {str(path)!r}')
        return path
    _creatable(path, option)
    return path


def check_output_file(value: str | os.PathLike, option: str = '--out') -> Path:
    """``value`` as an output file: writable if it exists, else its folder exists or can be created.

    Raises
    ------
    InputError
        Empty, an existing folder or another non-regular file, not writable, or below a file.
    """
    if not str(value).strip():
        raise InputError(f'{option}: empty output file name')
    path = Path(value)
    if path.exists():
        if path.is_dir():
            raise InputError(f'{option}: {str(path)!r} is a folder, not a file')
        if not path.is_file():
            raise InputError(f'{option}: {str(path)!r} exists and is not a regular file')
        if not os.access(path, os.W_OK):
            raise InputError(f'{option}: no write permission on {str(path)!r}')
        return path
    _creatable(path.parent if str(path.parent) else Path('.'), option)
    return path
