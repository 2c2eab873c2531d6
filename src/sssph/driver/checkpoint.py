"""Restart checkpoints: the integrator state of a run, with the case that produced it.

A checkpoint is one ``.npz`` file (no pickles) written atomically into the output
directory (``checkpoint.npz``): the resolved case as TOML, the sssph version, the step
and simulated time reached, the current (N, P) state, the implicit schemes' history
of past states, the snapshots at the output times reached, and the solver's
iteration counts. ``sssph run --resume DIR`` reads it back, rebuilds the problem
from the case, checks that the particles, chaos terms and time step are the same,
and continues; the continued run gives the same numbers as an uninterrupted one.

Checkpoints of sampling runs (Monte Carlo, collocation) hold only the case: their
finished batches are kept in ``method.cache_dir`` and are reused on resume.

Examples
--------
>>> import tempfile, numpy as np
>>> from sssph.config import load_case
>>> from sssph.solvers.timestepping import IntegratorState
>>> case = load_case("paper-dirichlet", ["domain.resolution=12"])
>>> T = np.arange(6.0).reshape(3, 2)
>>> st = IntegratorState(7, 3.5, T, ((3.0, T + 1),), T[None], np.array([4, 5]),
...                      "crank-nicolson")
>>> d = tempfile.TemporaryDirectory()
>>> path = write_checkpoint(f"{d.name}/checkpoint.npz", case, st, dt=0.5)
>>> ck = read_checkpoint(path)
>>> ck.case == case, ck.state.step, ck.state.history[0][0], ck.dt
(True, 7, 3.0, 0.5)
>>> d.cleanup()
"""

from __future__ import annotations

import json
import os
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sssph._version import __version__
from sssph.config import Case, load_case
from sssph.errors import SssphError
from sssph.solvers.timestepping import IntegratorState
from sssph.output.files import atomic_path

__all__ = ["Checkpoint", "CHECKPOINT_FILENAME", "write_checkpoint", "write_case_checkpoint",
           "read_checkpoint", "CheckpointError"]

#: File name of the checkpoint inside an output directory.
CHECKPOINT_FILENAME = "checkpoint.npz"
_FORMAT = "sssph-checkpoint-1"


class CheckpointError(SssphError):
    """A checkpoint is missing, unreadable or does not fit the run."""


@dataclass(frozen=True)
class Checkpoint:
    """A checkpoint read back: its case, the integrator state (None for a sampling
    run), the time step [s], the sssph version that wrote it and the path."""

    case: Case
    state: IntegratorState | None
    dt: float | None
    version: str
    path: Path
    kind: str
    #: arrays the run stored beside its state (e.g. ``probe_coefficients``)
    extra: dict[str, np.ndarray] = field(default_factory=dict)


def _meta(case: Case, kind: str, **extra: object) -> np.ndarray:
    meta = {"format": _FORMAT, "sssph_version": __version__, "kind": kind,
            "case_toml": case.to_toml(), "case_name": case.name, **extra}
    return np.array(json.dumps(meta))


def write_checkpoint(path: str | os.PathLike[str], case: Case, state: IntegratorState,
                     dt: float, extra: dict[str, np.ndarray] | None = None) -> Path:
    """Write the state of a Galerkin run atomically, with the arrays ``extra`` that
    the run keeps beside it (read back as :attr:`Checkpoint.extra`); returns the path."""
    target = Path(path)
    hist_t = np.array([h[0] for h in state.history], np.float64)
    # each past state its own entry: no stacked copy of up to 3 (N, P) arrays
    arrays: dict[str, Any] = {"meta": None, "T": state.T, "history_times": hist_t,
                              "snapshots": state.snapshots,
                              "iterations": np.asarray(state.iterations, np.int64)}
    arrays.update({f"history_{i}": h[1] for i, h in enumerate(state.history)})
    arrays.update({f"extra_{k}": v for k, v in (extra or {}).items()})
    meta = _meta(case, "galerkin", step=int(state.step), time=float(state.time),
                 dt=float(dt), integrator=state.integrator)
    arrays["meta"] = meta
    return _save(target, arrays)


def _save(target: Path, arrays: dict[str, Any]) -> Path:
    """``np.savez`` into `target`, atomically (parents created)."""
    target.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(target) as tmp:
        with open(tmp, "wb") as fh:
            np.savez(fh, **arrays)
    return target


def write_case_checkpoint(path: str | os.PathLike[str], case: Case) -> Path:
    """Record the case of a sampling run so that ``--resume`` can restart it."""
    return _save(Path(path), {"meta": _meta(case, "sampling")})


def read_checkpoint(path: str | os.PathLike[str]) -> Checkpoint:
    """Read a checkpoint file (or ``DIR/checkpoint.npz`` for a directory).

    Raises
    ------
    CheckpointError
        If there is none, or it is not an sssph checkpoint of a known format.
    """
    p = Path(path)
    if p.is_dir():
        p = p / CHECKPOINT_FILENAME
    if not p.is_file():
        where = p.parent if p.name == CHECKPOINT_FILENAME else p
        raise CheckpointError(f"--resume {where}: no checkpoint found ({p.name} is missing; "
                              f"it is written when a run is interrupted or every "
                              f"output.checkpoint_interval, and removed when a run completes)")
    import tomllib

    try:
        if not zipfile.is_zipfile(p):
            raise ValueError("not an .npz archive")
        with np.load(p, allow_pickle=False) as z:
            meta = json.loads(str(z["meta"]))
            arrays = {k: z[k] for k in z.files if k != "meta"}
        if meta.get("format") != _FORMAT:
            raise CheckpointError(f"--resume {p}: unknown checkpoint format "
                                  f"{meta.get('format')!r} (this sssph reads {_FORMAT})")
        case = load_case(tomllib.loads(meta["case_toml"]))
        version = str(meta["sssph_version"])
        if meta["kind"] == "sampling":
            return Checkpoint(case, None, None, version, p, "sampling")
        history = tuple((float(t), arrays[f"history_{i}"])
                        for i, t in enumerate(arrays["history_times"]))
        state = IntegratorState(int(meta["step"]), float(meta["time"]), arrays["T"],
                                history, arrays["snapshots"],
                                arrays["iterations"].astype(np.int64),
                                str(meta["integrator"]))
        if state.snapshots.ndim != 3 or state.snapshots.shape[1:] != state.T.shape:
            raise ValueError(f"snapshots {state.snapshots.shape} do not match the state "
                             f"{state.T.shape}")
        extra = {k[len("extra_"):]: v for k, v in arrays.items() if k.startswith("extra_")}
        return Checkpoint(case, state, float(meta["dt"]), version, p, "galerkin", extra)
    except CheckpointError:
        raise
    except SssphError as err:     # the stored case no longer validates
        raise CheckpointError(f"--resume {p}: its case is not valid for this sssph "
                              f"({err})") from None
    except (OSError, ValueError, KeyError, IndexError, TypeError, AttributeError,
            zipfile.BadZipFile, json.JSONDecodeError, tomllib.TOMLDecodeError) as err:
        raise CheckpointError(f"--resume {p}: not a readable sssph checkpoint "
                              f"({type(err).__name__}: {err})") from None
