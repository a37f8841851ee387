"""numba where it is installed, plain Python where it is not: one switch for every
compiled inner loop of the project (the plant's, the batch AFTC's).

``register_jitable`` marks a plain-Python function that compiled code may call (without
numba it returns the function unchanged); ``njit`` is numba's, or None without it.
``enabled()`` says whether to use compiled versions: numba is importable and
``PTSS_NO_JIT`` is unset, empty or 0 (``PTSS_NO_JIT=1`` selects the Python versions, the
reference); ``backend(choice)`` turns a code's ``backend='auto'|'compiled'|'python'``
argument into the one it runs. ``layout(name, fields)`` names the slots of a flat array
that compiled code works on. No ROS.
"""
from __future__ import annotations

from collections import namedtuple
import os
from pathlib import Path
from typing import Iterable

try:  # numba is optional (the ``fast`` extra): the Python versions are the reference
    from numba import njit
    from numba.extending import register_jitable
except ImportError:  # pragma: no cover - exercised where numba is absent
    njit = None

    def register_jitable(fn):
        return fn


def enabled() -> bool:
    """numba is importable and PTSS_NO_JIT does not ask for the Python versions."""
    return njit is not None and os.environ.get('PTSS_NO_JIT', '') in ('', '0')


def cacheable(module, dependencies) -> bool:
    """Whether numba may cache ``module``'s compiled functions: numba keys its cache on
    the module's own file, so a cached function would outlive an edit of a helper it
    calls in another module. Cached only while none of ``dependencies`` (modules) is
    newer than ``module`` (2 s of slack for a checkout's write order); after such an
    edit it compiles afresh in each process, until ``module``'s file is newer again."""
    mine = Path(module.__file__).stat().st_mtime
    return all(Path(m.__file__).stat().st_mtime <= mine + 2.0 for m in dependencies)


BACKENDS: tuple[str, ...] = ('auto', 'compiled', 'python')
"""The values of a ``backend`` argument: 'auto' is 'compiled' where :func:`enabled`, else
'python'; 'compiled' asks for numba whatever PTSS_NO_JIT says."""


def backend(choice: str) -> str:
    """'compiled' or 'python', the backend that ``choice`` (one of BACKENDS) runs.

    Raises:
        ValueError: a choice not in BACKENDS, or 'compiled' without numba installed.
    """
    if choice not in BACKENDS:
        raise ValueError(f'backend must be one of {", ".join(BACKENDS)}, got {choice!r}')
    if choice == 'auto':
        return 'compiled' if enabled() else 'python'
    if choice == 'compiled' and njit is None:
        raise ValueError("backend 'compiled' needs numba (pip install numba), which is not "
                         "installed; 'auto' runs the Python version")
    return choice


def layout(name: str, fields: Iterable[str]):
    """The index of each name of ``fields`` in an array laid out in that order, as the
    attributes of a namedtuple called ``name``: ``layout('P', ('k1', 'k2')).k2 == 1``.
    numba reads a global namedtuple as constants, so compiled ``p[P.k2]`` costs what
    ``p[1]`` does; adding a slot is adding its name.

    Raises:
        ValueError: a repeated name, or one that is not an identifier.
    """
    names = tuple(fields)
    return namedtuple(name, names)(*range(len(names)))
