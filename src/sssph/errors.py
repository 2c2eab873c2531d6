"""Exceptions that carry a one-line message meant for the user.

Every error that a user can fix (a bad case key, an ill-posed problem, a missing
file) is raised as a :class:`SssphError`; the command-line tool prints its message
on one line and exits with a non-zero status, without a traceback: 2 for input
errors, 1 for a run that failed (:class:`RunError`), 130 for an interrupted run
(:class:`RunInterrupted`).
"""

from __future__ import annotations

__all__ = ["SssphError", "CaseError", "IllPosedError", "RunError", "RunInterrupted"]


class SssphError(Exception):
    """Base class for errors whose message tells the user what to fix."""

    #: exit status of the command-line tool for this error
    exit_code = 2


class CaseError(SssphError, ValueError):
    """A case-file key has a bad value, or is unknown.

    Parameters
    ----------
    key : str
        Dotted key, e.g. ``"time.integrator"`` (the case file itself:
        :class:`CaseFileError`).
    message : str
        What is wrong and what is allowed.
    """

    def __init__(self, key: str, message: str) -> None:
        self.key = key
        super().__init__(f"case key '{key}': {message}")


class CaseFileError(CaseError):
    """The case itself (the command line's CASE: a file or a built-in name) cannot be
    read; the message names the file. ``key`` is ``"CASE"``."""

    def __init__(self, message: str) -> None:
        self.key = "CASE"
        ValueError.__init__(self, message)


class IllPosedError(SssphError):
    """The stochastic Galerkin problem is not well posed (conductivity not definite)."""


class RunError(SssphError):
    """A run failed after its input was accepted (non-finite or unbounded temperatures,
    a solver that did not converge); the CLI exits with status 1."""

    exit_code = 1


class RunInterrupted(SssphError):
    """A run was stopped by the user (SIGINT/SIGTERM) after writing a checkpoint.

    Attributes
    ----------
    checkpoint : str or None
        Path of the checkpoint written, if any.
    """

    exit_code = 130

    def __init__(self, message: str, checkpoint: str | None = None) -> None:
        self.checkpoint = checkpoint
        super().__init__(message)


class SssphWarning(UserWarning):
    """Something the user should know about an accepted case (the command line prints it
    as one line, ``sssph: warning: ...``)."""
