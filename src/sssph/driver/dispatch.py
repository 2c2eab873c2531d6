"""The entry point of a run: validate the case and its memory, then run the method it
names (the dispatch on ``method.name`` sits above the Galerkin and sampling drivers).

Examples
--------
>>> res = run("paper-dirichlet", overrides=["domain.resolution=12", "chaos.order=0",
...                                          "time.end=15"], progress=False)
>>> res.dataset["mean"].sizes["time"], bool(res.dataset["mean"].max() <= 100.0)
(2, True)
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

from sssph.config import Case, load_case
from sssph.driver.galerkin import run_adaptive, run_galerkin
from sssph.driver.memory import check_memory
from sssph.driver.sampling import run_sampling
from sssph.driver.threads import thread_team
from sssph.output.dataset import Result

__all__ = ["run"]


def run(case: Case | str | Path | Mapping[str, Any] = "paper-dirichlet",
        overrides: Sequence[str] = (), *,
        progress: bool | str | Callable[[int, int], None] = True,
        checkpoint: str | Path | None = None, resume: bool = False,
        catch_signals: bool | None = None) -> Result:
    """Run a case and return its :class:`~sssph.output.dataset.Result` (nothing is written
    except checkpoints, when asked for).

    Parameters
    ----------
    case : Case, str, Path or mapping
        A case, the name of a built-in case, a TOML file or a nested dict.
    overrides : sequence of str
        ``KEY=VALUE`` overrides.
    progress : bool, str or callable
        True or ``"auto"``: a progress bar on a terminal, else log lines on stderr;
        ``"bar"``, ``"log"``, False; or a callable ``progress(done, total)``.
    checkpoint : path, optional
        Checkpoint file (:mod:`sssph.driver.checkpoint`), written every
        ``output.checkpoint_interval`` of simulated time and when the run is
        interrupted (SIGINT/SIGTERM; then :class:`~sssph.errors.RunInterrupted` is
        raised after writing it). Galerkin runs only.
    resume : bool
        Continue from ``checkpoint`` (which must exist and belong to this case).
    catch_signals : bool, optional
        Turn SIGINT/SIGTERM into a clean stop after the current step (default: when
        ``checkpoint`` is given).

    Raises
    ------
    CaseError, IllPosedError
        Bad input (before any work).
    RunError
        The temperatures became non-finite or left the range of the maximum principle
        (with the step, time and particle).
    RunInterrupted
        After a signal (with the checkpoint written, if any).
    """
    case = load_case(case, overrides)  # type: ignore[arg-type]
    check_memory(case)
    if case.chaos.adaptive and resume and case.method.name == "galerkin":
        from sssph.errors import CaseError
        raise CaseError("chaos.adaptive", "an adaptive run cannot be resumed (it keeps "
                        "no checkpoint); run it again")
    # the cores free at the start (sssph.driver.threads); results do not depend on it
    with thread_team() as team:
        if case.method.name != "galerkin":
            result = run_sampling(case, progress=progress)  # type: ignore[arg-type]
        elif case.chaos.adaptive:
            result = run_adaptive(case, progress, catch_signals=catch_signals)
        else:
            result = run_galerkin(case, progress, checkpoint=checkpoint, resume=resume,
                                  catch_signals=catch_signals)
    result.dataset.attrs["threads"] = team.threads
    result.dataset.attrs["threads_choice"] = team.reason
    return result
