"""numba where it is installed, plain Python where it is not: one switch for every
compiled inner loop of the project (the plant's, the batch AFTC's).

``register_jitable`` marks a plain-Python function that compiled code may call (without
numba it returns the function unchanged); ``njit`` is numba's, or None without it.
``enabled()`` says whether to use compiled versions: numba is importable and
``PTSS_NO_JIT`` is unset, empty or 0 (``PTSS_NO_JIT=1`` selects the Python versions, the
reference). No ROS.
"""
from __future__ import annotations

import os
from pathlib import Path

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
