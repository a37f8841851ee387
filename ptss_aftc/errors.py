"""The one base of every error the package raises on purpose.

Each module's own error (``BagError``, ``ParameterError``, ``ScenarioError``, …)
derives from :class:`PtssError`, so a command catches ``PtssError`` and prints its
message on one line; anything else is a bug and keeps its traceback.
"""
from __future__ import annotations

__all__ = ['PtssError']


class PtssError(Exception):
    """An error of ptss_aftc or ptss_sim with a message meant for the user."""
