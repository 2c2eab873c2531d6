"""Command-line tool: ``sssph run|cases|show|plot|compare``.

Argument parsing only; the work is done by :func:`sssph.run` and the output writers.
Errors the user can fix are printed on one line (``sssph: error: ...``) with exit
status 2 and no traceback.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any, NoReturn, Sequence

from sssph._version import __version__
from sssph.errors import SssphError

if TYPE_CHECKING:
    from sssph.config import Case

__all__ = ["main", "build_parser", "check_output_directory"]

EXIT_USAGE = 2
EXIT_FAILURE = 1


class _Parser(argparse.ArgumentParser):
    """argparse with the tool's one-line error format (status 2, no usage block)."""

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_USAGE, f"sssph: error: {message} (see '{self.prog} --help')\n")


def build_parser() -> argparse.ArgumentParser:
    """The ``sssph`` argument parser."""
    from sssph.config import METHODS

    p = _Parser(
        prog="sssph",
        description="Stochastic spectral SPH: heat conduction with a random conductivity, "
                    "solved by intrusive stochastic Galerkin on SPH particles.")
    p.add_argument("--version", action="version", version=f"sssph {__version__}")
    p.add_argument("--debug", action="store_true",
                   help="show the full traceback of an error instead of one line")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")

    def add_case_args(sp: argparse.ArgumentParser, optional: bool) -> None:
        if optional:
            sp.add_argument("case", nargs="?", default=None, metavar="CASE",
                            help="TOML case file or built-in case name (default: "
                                 "paper-dirichlet; see 'sssph cases')")
        else:
            sp.add_argument("case", metavar="CASE", help="TOML case file or built-in case name")
        sp.add_argument("--set", dest="overrides", action="append", default=[],
                        metavar="KEY=VALUE",
                        help="override a case key with a TOML value, e.g. "
                             "--set domain.resolution=100 (repeatable; the later wins)")

    r = sub.add_parser("run", help="run a case and write results.nc, VTK and figures")
    add_case_args(r, optional=True)
    r.add_argument("--out", metavar="DIR", help="output directory (default results/<case>)")
    r.add_argument("--method", choices=METHODS, help="shorthand for --set method.name=NAME")
    r.add_argument("--scheduler", metavar="ADDRESS",
                   help="Dask scheduler address for monte-carlo/collocation runs")
    r.add_argument("-q", "--quiet", action="store_true",
                   help="no progress bar, log lines or summary (errors are still printed)")
    r.add_argument("--resume", metavar="DIR",
                   help="continue the interrupted run whose checkpoint is in DIR (the case "
                        "is read from the checkpoint; results are written to DIR)")
    r.add_argument("--progress", choices=("auto", "bar", "log"), default="auto",
                   help="progress display: a bar on a terminal, else log lines (auto)")

    sub.add_parser("cases", help="list the built-in cases")

    s = sub.add_parser("show", help="print the fully resolved case as TOML")
    add_case_args(s, optional=False)

    pl = sub.add_parser("plot", help="draw the figures of an existing results.nc")
    pl.add_argument("results", metavar="RESULTS", help="results.nc or the directory holding it")
    pl.add_argument("--out", metavar="DIR", help="figure directory (default: beside results.nc)")

    c = sub.add_parser("compare", help="Galerkin vs collocation vs Monte Carlo on one case")
    add_case_args(c, optional=True)
    c.add_argument("--out", metavar="DIR", help="output directory (default results/compare-<case>)")
    c.add_argument("--quick", action="store_true", help="fewer orders/levels/samples")
    v = sub.add_parser("verify", help="spot-check a run's chaos surrogate against "
                                      "deterministic solves at random inputs")
    v.add_argument("results", metavar="DIR", help="results.nc or the directory holding it")
    v.add_argument("--samples", type=int, default=20, metavar="N",
                   help="deterministic solves at seeded germ values (default 20)")
    v.add_argument("--seed", type=int, default=0, metavar="S", help="seed (default 0)")
    v.add_argument("--tolerance", type=float, default=0.05, metavar="TOL",
                   help="largest error allowed, as a fraction of the largest std "
                        "(default 0.05)")
    v.add_argument("--workers", type=int, default=1, metavar="W",
                   help="Dask worker processes for the solves (default 1: in-process)")
    v.add_argument("--scheduler", metavar="ADDRESS", help="Dask scheduler address")
    v.add_argument("--progress", choices=("auto", "bar", "log", "off"), default="auto",
                   help="progress of the solves: a bar on a terminal, else log lines "
                        "(auto), or off")
    return p


def _cmd_verify(args: argparse.Namespace) -> int:
    from sssph.driver.verify import verify_results
    from sssph.output.surrogate import Surrogate

    # a missing or unreadable file, or one with nothing to verify: before any output
    if Surrogate.open(args.results).dim == 0:
        raise SssphError(f"{args.results}: a deterministic run (no random variables): "
                         f"nothing to verify")
    print(f"verify {args.results}: {args.samples} deterministic solve(s) at seeded germ "
          f"values (seed {args.seed})", flush=True)
    v = verify_results(args.results, args.samples, args.seed, args.tolerance,
                       workers=args.workers, scheduler=args.scheduler,
                       progress=False if args.progress == "off" else args.progress)
    s, t, i = v.worst
    verdict = "passed" if v.passed else "FAILED"
    print(f"  max error {v.max_error:.3g} K = {100 * v.relative_max:.3g} % of the largest "
          f"std ({v.max_std:.4g} K), at particle {i}, t = {t:g} s, sample {s}")
    print(f"  RMS error {v.rms_error:.3g} K = {100 * v.relative_rms:.3g} % of the RMS std "
          f"({v.rms_std:.4g} K)")
    print(f"  tolerance {100 * v.tolerance:g} % of the largest std: {verdict}")
    return 0 if v.passed else EXIT_FAILURE


def check_output_directory(out: Path) -> None:
    """Refuse an output directory that the run could not write at its end, before any
    work: an existing non-directory, an ancestor that is a file, or a nearest existing
    ancestor (or the directory itself) without write permission."""
    if out.exists() and not out.is_dir():
        raise SssphError(f"--out {out}: exists and is not a directory; choose another "
                         f"--out or remove that file")
    probe = out
    while not probe.exists():
        parent = probe.parent
        if parent == probe:
            break
        probe = parent
    if probe.exists() and not probe.is_dir():
        raise SssphError(f"--out {out}: {probe} is a file, so the directory cannot be "
                         f"created; choose another --out")
    if probe.exists() and not os.access(probe, os.W_OK | os.X_OK):
        raise SssphError(f"--out {out}: {probe} is not writable by this user; choose "
                         f"another --out")


def _cmd_cases() -> int:
    from sssph.config import builtin_cases

    cases = builtin_cases()
    width = max(len(n) for n in cases)
    for name, desc in cases.items():
        print(f"{name:<{width}}  {desc}")
    return 0


def _cmd_show(args: argparse.Namespace) -> int:
    from sssph.config import load_case

    from sssph.config.load import case_source

    case = load_case(args.case, args.overrides)
    # the case file's layout and comments, with the resolved values
    sys.stdout.write(case.to_toml(case_source(args.case)[0]))
    return 0


def _cmd_run(args: argparse.Namespace) -> int:
    from sssph.config import load_case
    from sssph.driver.checkpoint import CHECKPOINT_FILENAME, read_checkpoint
    from sssph.driver.memory import check_memory, estimate_memory, format_bytes

    overrides = list(args.overrides)
    if args.method:
        overrides.append(f"method.name={args.method}")
    if args.scheduler:
        overrides.append(f"method.scheduler={json.dumps(args.scheduler)}")
    resume = args.resume is not None
    if resume:
        if args.case is not None or overrides:
            raise SssphError("--resume DIR takes the case from DIR's checkpoint; give no "
                             "CASE, --set, --method or --scheduler with it")
        if args.out is not None and Path(args.out) != Path(args.resume):
            raise SssphError(f"--resume {args.resume} writes its results into that "
                             f"directory; drop --out {args.out}")
        ck = read_checkpoint(args.resume)
        case, out, resume = ck.case, ck.path.parent, ck.kind == "galerkin"
        where = (f"at step {ck.state.step} (t = {ck.state.time:.6g} s)"
                 if ck.state is not None else "(sampling run: finished batches are reused)")
        version = ck.version
        del ck                # run() reads the state again; don't hold a second copy
    else:
        case = load_case(args.case or "paper-dirichlet", overrides)
        out = Path(args.out) if args.out else Path("results") / case.name
    check_output_directory(out)
    ckpt = out / CHECKPOINT_FILENAME
    quiet = args.quiet
    check_memory(case)        # refuse before printing anything
    progress: bool | str = False if quiet else args.progress
    from sssph.driver.runtime import directory_lock

    with directory_lock(out):
        if not quiet:
            print(f"{case.name}: memory estimate {format_bytes(estimate_memory(case).total)}")
            if args.resume is not None:
                print(f"{case.name}: resuming from {ckpt} {where}")
                if version != __version__:
                    print(f"{case.name}: note: the checkpoint was written by sssph "
                          f"{version}, this is {__version__}; the continued run mixes "
                          f"the two versions' numbers")
            elif ckpt.exists():
                print(f"{case.name}: note: {ckpt} holds the checkpoint of an interrupted "
                      f"run; this run starts afresh and will replace it (use --resume "
                      f"{out} to continue that run instead)")
            elif (out / "results.nc").exists() or (out / "figures").is_dir() \
                    or (out / "vtk").is_dir():
                print(f"{case.name}: note: {out} holds the results of an earlier run; "
                      f"this run will replace them when it finishes")
        return _run_locked(args, case, out, ckpt, resume, progress)


def _run_locked(args: argparse.Namespace, case: "Case", out: Path, ckpt: Path, resume: bool,
                progress: bool | str) -> int:
    from sssph.driver.checkpoint import write_case_checkpoint
    from sssph.driver.memory import format_bytes, peak_rss
    from sssph.driver.dispatch import run

    quiet = args.quiet
    if case.method.name == "galerkin":
        result = run(case, progress=progress, checkpoint=ckpt, resume=resume)
    else:
        # sampling: finished batches are cached (method.cache_dir); the checkpoint
        # records the case so that --resume can restart it
        write_case_checkpoint(ckpt, case)
        import signal
        import threading

        # a scheduler's SIGTERM stops a sampling run like Ctrl-C (finished batches stay)
        term = None
        if threading.current_thread() is threading.main_thread():
            term = signal.signal(signal.SIGTERM, signal.default_int_handler)
        try:
            result = run(case, progress=progress)
        except SssphError:
            ckpt.unlink(missing_ok=True)      # a failed run: nothing to resume
            raise
        except KeyboardInterrupt:
            from sssph.errors import RunInterrupted
            kept = ("the finished sample batches are kept in method.cache_dir"
                    if case.method.cache_dir != "off" else
                    "method.cache_dir is off, so the samples will be solved again")
            raise RunInterrupted(f"interrupted; {kept}; continue with 'sssph run --resume "
                                 f"{out}'", str(ckpt)) from None
        finally:
            if term is not None:
                signal.signal(signal.SIGTERM, term)
    from sssph.driver.runtime import catch_interrupts

    import time

    t_write = time.perf_counter()
    # the handler is in place before the line says so: a Ctrl-C after it is held
    with catch_interrupts(after="the results are written first") as flag:
        if not quiet:
            print(f"{case.name}: writing {', '.join(case.output.formats)} to {out}{os.sep}",
                  flush=True)
        paths = result.write(str(out))
        if ckpt.exists():
            ckpt.unlink()
    t_write = time.perf_counter() - t_write
    held = flag.name or result.interrupted
    if held:
        from sssph.errors import RunInterrupted
        raise RunInterrupted(f"interrupted by {held} after the run; the results were "
                             f"completed and written to {out}")
    if not quiet:
        import numpy as np

        ds = result.dataset
        t = float(ds["time"][-1])
        mean = ds["mean"].isel(time=-1)
        std = ds["std"].isel(time=-1)
        run_s = result.timings.get("total", 0.0)
        steps = ds.attrs.get("n_steps", "?")
        resumed = int(ds.attrs.get("resumed_at_step", -1))
        if resumed >= 0 and isinstance(steps, (int, np.integer)):
            steps = f"{int(steps) - resumed} (steps {resumed + 1}-{int(steps)}, resumed)"
        print(f"{case.name}: {ds.sizes['particle']} particles, {ds.sizes['mode']} chaos "
              f"term(s), {steps} steps of "
              f"{float(ds.attrs.get('dt', float('nan'))):.4g} s "
              f"({ds.attrs.get('integrator', case.time.integrator)}), {run_s + t_write:.2f} "
              f"s wall (run {run_s:.2f} s, "
              f"output {t_write:.2f} s)")
        worst = int(np.nanargmax(std.values)) if np.isfinite(std.values).any() else 0
        x_mm = 1e3 * ds["position"].values[worst]
        where = (f" at ({', '.join(f'{v:.3g}' for v in x_mm)}) mm" if float(std.max()) > 0
                 else "")
        print(f"  t = {t:g} s: mean T in [{float(mean.min()):.3f}, {float(mean.max()):.3f}] °C, "
              f"max std {float(std.max()):.4f} °C{where}")
        grouped = "sobol_total_group" in ds and ds.sizes.get("group", 0) > 1
        if ("sobol_total" in ds or grouped) and float(std.max()) > 0:
            # the input with the largest share of the variance, summed over the particles
            sobol = ds["sobol_total_group" if grouped else "sobol_total"]
            total = np.nan_to_num(sobol.isel(time=-1).values)   # (particle, kl or group)
            var = np.nan_to_num(std.values) ** 2
            share = var @ total / max(float(var.sum()), 1e-300)
            k = int(np.argmax(share))
            if grouped:
                label = f"{ds['group'].values[k]} ("
            else:
                m = int(ds["kl"].values[k])
                label = f"xi_{m} (KL variable {m}; "
            print(f"  dominant input: {label}total Sobol index {total[worst, k]:.2f} where "
                  f"the std is largest, {share[k]:.2f} of the variance summed over the "
                  f"particles)")
        if grouped and float(std.max()) > 0:
            from sssph.uq.statistics import dominant_shares

            shares = dominant_shares(ds["sobol_total_group"].isel(time=-1).values,
                                     ds["volume"].values)
            parts = ", ".join(f"{g} {100 * a:.0f} %" for g, a in
                              sorted(zip(ds["group"].values.tolist(), shares),
                                     key=lambda x: -x[1]) if a > 0)
            print(f"  inputs: share of the domain where each has the largest total Sobol "
                  f"index: {parts}")
        if "wall_power" in ds:
            power = ds["wall_power"].isel(time=-1).values
            unit = ds["wall_power"].attrs.get("units", "W")
            names = [str(b) for b in ds["boundary"].values]
            shown = ", ".join(f"{b} {p:.4g}" for b, p in zip(names, power))
            print(f"  wall power at t = {t:g} s ({unit.replace(' m-1', '/m')}, into the "
                  f"body): {shown}; total {float(power.sum()):.4g}")
        if "chaos_error_estimate_max" in ds:
            print(f"  chaos truncation: estimated std error at most "
                  f"{float(ds['chaos_error_estimate_max'].max()):.3g} °C (order "
                  f"{case.chaos.order}; one order more changes the std by that much)")
        if ds.attrs.get("kl_truncation"):     # how M was chosen (clusters kept whole)
            lost = ""
            if "kl_std_lost_estimate" in ds:
                lost = (f"; the dropped terms would add roughly "
                        f"{float(ds['kl_std_lost_estimate'].isel(time=-1).max()):.2g} °C of std")
            print(f"  KL: {ds.attrs['kl_truncation']} ({ds.attrs.get('kl_method', '?')}, "
                  f"{100 * float(ds.attrs.get('kl_captured_fraction', float('nan'))):.1f} % "
                  f"of the variance{lost})")
        print(f"  wrote {len(paths)} file(s) to {out}{os.sep}")
        print(f"  peak memory {format_bytes(peak_rss())}")
    return 0


def _cmd_plot(args: argparse.Namespace) -> int:
    from sssph.output.netcdf import read_results
    from sssph.output.figures import write_figures

    src = Path(args.results)
    try:
        ds = read_results(src)
    except (FileNotFoundError, ValueError, OSError) as err:
        raise SssphError(f"RESULTS {src}: {err}") from None
    out = Path(args.out) if args.out else (src if src.is_dir() else src.parent) / "figures"
    check_output_directory(out)
    paths = write_figures(ds, out)
    print(f"wrote {len(paths)} figure(s) to {out}{os.sep}")
    return 0


def _cmd_compare(args: argparse.Namespace) -> int:
    from sssph.config import load_case
    from sssph.driver.compare import run_comparison

    case = load_case(args.case or "paper-dirichlet", args.overrides)
    out = Path(args.out) if args.out else Path("results") / f"compare-{case.name}"
    check_output_directory(out)
    comp = run_comparison(case, out, quick=args.quick)
    names = ", ".join(Path(p).name for p in comp.paths.values())
    print(f"{case.name}: wrote {names} to {out}{os.sep}")
    return 0


def _one_line_warnings() -> None:
    """Print sssph's own warnings as ``sssph: warning: ...`` (one line, no source line);
    other warnings as Python prints them."""
    import warnings

    from sssph.errors import SssphWarning

    original = warnings.showwarning
    if getattr(original, "sssph", False):
        return

    def show(message: Warning | str, category: type[Warning], filename: str, lineno: int,
             file: Any = None, line: str | None = None) -> None:
        if issubclass(category, SssphWarning):
            print(f"sssph: warning: {' '.join(str(message).split())}", file=sys.stderr)
        else:
            original(message, category, filename, lineno, file, line)
    show.sssph = True  # type: ignore[attr-defined]
    warnings.showwarning = show


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``sssph`` and ``python -m sssph``; returns the exit status (130, with
    one line and no traceback, for a Ctrl-C at any moment, start-up included)."""
    try:
        _one_line_warnings()
        parser = build_parser()
        args = parser.parse_args(argv)
    except KeyboardInterrupt:
        print("sssph: interrupted", file=sys.stderr)
        return 130
    if args.command is None:
        parser.print_help()
        return EXIT_USAGE
    try:
        if args.command == "cases":
            return _cmd_cases()
        if args.command == "show":
            return _cmd_show(args)
        if args.command == "run":
            return _cmd_run(args)
        if args.command == "plot":
            return _cmd_plot(args)
        if args.command == "compare":
            return _cmd_compare(args)
        if args.command == "verify":
            return _cmd_verify(args)
    except SssphError as err:
        if args.debug:
            raise
        from sssph.errors import RunInterrupted

        kind = "" if isinstance(err, RunInterrupted) else "error: "
        print(f"sssph: {kind}{' '.join(str(err).split())}", file=sys.stderr)
        return int(getattr(err, "exit_code", EXIT_USAGE))
    except KeyboardInterrupt:
        if args.debug:
            raise
        print("sssph: interrupted", file=sys.stderr)
        return 130
    except MemoryError:
        if args.debug:
            raise
        print("sssph: error: out of memory (the estimate printed before the run was too "
              "low for this case; lower domain.resolution or chaos.order)", file=sys.stderr)
        return EXIT_FAILURE
    except Exception as err:  # a bug or an environment failure: one line, status 1
        if args.debug:
            raise
        text = " ".join(str(err).split())
        print(f"sssph: error: {type(err).__name__}: {text} (run failed; rerun with "
              f"'sssph --debug ...' for the traceback)", file=sys.stderr)
        return EXIT_FAILURE
    parser.error(f"unknown command {args.command!r}")
    return EXIT_USAGE  # pragma: no cover
