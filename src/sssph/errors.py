"""Exceptions that carry a one-line message meant for the user.

Every error that a user can fix (a bad case key, an ill-posed problem, a missing
file) is raised as a :class:`SssphError`; the command-line tool prints its message
on one line and exits with a non-zero status, without a traceback.
"""

from __future__ import annotations

__all__ = ["SssphError", "CaseError", "IllPosedError"]


class SssphError(Exception):
    """Base class for errors whose message tells the user what to fix."""


class CaseError(SssphError, ValueError):
    """A case-file key has a bad value, or is unknown.

    Parameters
    ----------
    key : str
        Dotted key, e.g. ``"time.integrator"``.
    message : str
        What is wrong and what is allowed.
    """

    def __init__(self, key: str, message: str) -> None:
        self.key = key
        super().__init__(f"case key '{key}': {message}")


class IllPosedError(SssphError):
    """The stochastic Galerkin problem is not well posed (conductivity not definite)."""
