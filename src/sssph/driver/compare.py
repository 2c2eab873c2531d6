r"""Galerkin against collocation and Monte Carlo on one case: error against cost.

:func:`run_comparison` (``sssph compare CASE``) solves one case by

- intrusive Galerkin at chaos orders 1–4,
- collocation on tensor and Smolyak Gauss–Hermite grids at levels 1–4,
- Monte Carlo (random points) with 10², 10³ and 10⁴ samples,

with the same particles, KL terms, operators **and time discretisation** for all
(Crank–Nicolson with a fixed step, ``dt`` below, so that every method carries the same
time error and only the stochastic error is compared), and measures each against a
reference that none of them shares: the moments of a tensor Gauss–Hermite rule with
``reference_level`` (6) points per variable computed by direct quadrature of the
deterministic solutions (no chaos truncation, no Galerkin projection). The Galerkin
run of ``check_order`` (6) is reported beside it as a cross-check.

Error norms, at the final output time t_end:

.. math::

    e_\sigma = \frac{\max_i |\sigma_i - \sigma^{ref}_i|}{\max_i \sigma^{ref}_i},\qquad
    e_\mu = \frac{\max_i |\mu_i - \mu^{ref}_i|}{\max_i |\mu^{ref}_i - T_{init}|},

(the mean's error relative to the largest temperature rise). Collocation moments are
its direct quadrature moments (``quadrature_mean``/``quadrature_std``); Monte Carlo
moments are the sample moments. One Monte Carlo run's error is one draw of a random
variable, so beside it the table gives the median and 10–90 % range over 20 other
seeds (:func:`monte_carlo_error_spread`: the same sample sizes drawn on the
reference's own order-5 chaos projection, which is exact to far below the sampling
error, so no further solves are needed), and the cost to reach a target uses that
median with the n^(-1/2) law (:func:`cost_to_reach`). Orders and levels are discrete:
their cost to reach a target is that of the cheapest run that reaches it.

Cost: wall time of each run (setup, solve and post-processing, in this process, one
thread unless ``threads`` says otherwise), and deterministic-solve equivalents: the
number of deterministic solves for the sampling methods, and for Galerkin its wall
time divided by the wall time of one deterministic run (the same case with
``chaos.order = 0``, median of three). Sampling runs solve their samples in batches
(an (N, S) state per batch), so their wall time per sample is below that of one lone
deterministic run; the table gives both.

Outputs in ``out_dir``: ``comparison.png`` (error in std and mean against wall time
and against solve equivalents), ``comparison.csv``, ``comparison.json``,
``comparison.md`` and ``runs/*.npz`` (each run's moments and cost; a rerun reuses them
unless ``fresh``).
"""

from __future__ import annotations

import csv
import json
import math
import os
import platform
import time as _time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np
from numpy.typing import NDArray

__all__ = ["ComparisonRow", "Comparison", "run_comparison", "comparison_plan",
           "cost_to_reach", "COMPARISON_DT"]

FloatArray = NDArray[np.float64]

#: Crank–Nicolson step [s] shared by every method of the comparison.
COMPARISON_DT = 2.5
TARGETS = (1e-2, 1e-3)


@dataclass(frozen=True)
class ComparisonRow:
    """One run: method family (``galerkin``, ``collocation-tensor``,
    ``collocation-smolyak``, ``monte-carlo``, ``reference``, ``deterministic``), its
    parameter (order, level or samples), the number of deterministic solves (NaN for
    Galerkin), wall time [s], solve equivalents (wall ÷ one deterministic run),
    errors in std and mean (max-norm, module docstring), their relative L2
    (volume-weighted) versions, and for Monte Carlo the median (and 10th, 90th
    percentiles) of the std error over 20 other seeds of the same size
    (:func:`monte_carlo_error_spread`)."""

    method: str
    parameter: int
    label: str
    n_solves: float
    wall_time_s: float
    equivalents: float
    error_std: float
    error_mean: float
    error_std_l2: float
    error_mean_l2: float
    expected_error_std: float = float("nan")
    expected_error_std_p10: float = float("nan")
    expected_error_std_p90: float = float("nan")


@dataclass
class Comparison:
    """All rows, the cost to reach each target error per method, and file paths."""

    rows: list[ComparisonRow]
    reach: dict[str, dict[str, dict[str, Any]]]
    meta: dict[str, Any]
    paths: dict[str, Path] = field(default_factory=dict)

    def table(self) -> str:
        """The markdown table of :attr:`rows` and of :attr:`reach`."""
        return _markdown(self)


def comparison_plan(quick: bool = False) -> dict[str, list[int]]:
    """Orders, levels and sample counts of a comparison (``quick``: fewer)."""
    if quick:
        # about a minute on 2 cores at the default case (benchmarks/README.md)
        return {"galerkin": [1, 2], "collocation-tensor": [1, 2],
                "collocation-smolyak": [1, 2, 3], "monte-carlo": [100, 300]}
    return {"galerkin": [1, 2, 3, 4], "collocation-tensor": [1, 2, 3, 4],
            "collocation-smolyak": [1, 2, 3, 4], "monte-carlo": [100, 1000, 10000]}


def cost_to_reach(costs: Sequence[float], errors: Sequence[float], target: float,
                  n_solves: Sequence[float] | None = None, mc: bool = False
                  ) -> dict[str, Any]:
    """Cost at which a method first reaches ``target``.

    Orders and levels are discrete: the cheapest run whose error is <= ``target``.
    Monte Carlo can take any n: from the largest run (n_max, e, cost), the
    e ∝ n^(-1/2) law gives n = n_max (e / target)² at cost × n / n_max (an
    interpolation when e < target, an extrapolation beyond it).
    """
    c = np.asarray(costs, float)
    e = np.asarray(errors, float)
    ns = np.full(c.size, np.nan) if n_solves is None else np.asarray(n_solves, float)
    if mc:
        if not len(c) or not e[-1] > 0:
            return {"cost_s": None, "n_solves": None, "how": "no data", "extrapolated": False}
        k = int(np.argmax(ns)) if n_solves is not None else int(np.argmax(c))
        f = (e[k] / target) ** 2
        return {"cost_s": float(c[k] * f), "n_solves": float(ns[k] * f),
                "how": f"n^(-1/2) law from the {ns[k]:g}-sample run",
                "extrapolated": bool(f > 1.0)}
    ok = np.flatnonzero(e <= target)
    if ok.size == 0:
        return {"cost_s": None, "n_solves": None, "how": "not reached", "extrapolated": False}
    k = int(ok[np.argmin(c[ok])])
    return {"cost_s": float(c[k]), "n_solves": float(ns[k]), "how": f"run {k}",
            "extrapolated": False}


def monte_carlo_error_spread(coefficients: FloatArray, basis: Any, ref_std: FloatArray,
                             n: int, seeds: Sequence[int], chunk: int = 2048
                             ) -> FloatArray:
    r"""The std error (max norm, as in the table) that n random Monte Carlo samples
    make, for each seed: the samples are drawn as in a run (``sample_points``) and
    evaluated on a chaos surrogate :math:`\sum_\alpha c_\alpha \Psi_\alpha` (here the
    reference's own order-5 projection, whose error is far below the sampling error),
    so that the seed-to-seed spread of a Monte Carlo run is known without re-solving.
    Returns (len(seeds),) errors."""
    from sssph.uq.quadrature import sample_points

    c = np.asarray(coefficients, np.float64)                  # (N, P)
    out = []
    for seed in seeds:
        xi = basis.from_normal(sample_points(n, basis.dim, "random", int(seed)))
        s1 = np.zeros(c.shape[0])
        s2 = np.zeros(c.shape[0])
        for a in range(0, n, chunk):
            d = basis.evaluate(xi[a:a + chunk])[:, 1:] @ c[:, 1:].T   # T - c_0, (S, N)
            s1 += d.sum(axis=0)
            s2 += (d * d).sum(axis=0)
        std = np.sqrt(np.maximum(s2 - s1 * s1 / n, 0.0) / (n - 1))
        out.append(float(np.max(np.abs(std - ref_std)) / np.max(ref_std)))
    return np.asarray(out)


def _errors(mean: FloatArray, std: FloatArray, ref_mean: FloatArray, ref_std: FloatArray,
            volumes: FloatArray, t_init: float) -> tuple[float, float, float, float]:
    es = float(np.max(np.abs(std - ref_std)) / np.max(ref_std))
    em = float(np.max(np.abs(mean - ref_mean)) / np.max(np.abs(ref_mean - t_init)))
    v = volumes / volumes.sum()
    es2 = float(np.sqrt(v @ (std - ref_std) ** 2) / np.sqrt(v @ ref_std**2))
    em2 = float(np.sqrt(v @ (mean - ref_mean) ** 2) / np.sqrt(v @ (ref_mean - t_init) ** 2))
    return es, em, es2, em2


def _base_case(case: Any, dt: float) -> Any:
    from sssph.config import load_case

    return load_case(case, ["time.integrator=crank-nicolson", f"time.dt={dt!r}",
                            'output.formats=["netcdf"]', "method.name=galerkin"])


def run_comparison(case: Any, out_dir: str | Path, quick: bool = False, *,
                   dt: float = COMPARISON_DT, reference_level: int = 6, check_order: int = 6,
                   threads: int | None = 1, workers: int = 1, fresh: bool = False,
                   mc_seeds: int = 20,
                   plan: dict[str, list[int]] | None = None,
                   progress: Callable[[str], None] | None = print) -> Comparison:
    """Run the comparison (module docstring) and write its figure and tables.

    Parameters
    ----------
    case : Case, str or Path
        The case (its ``time.integrator``/``time.dt`` are replaced by Crank–Nicolson
        with ``dt`` for every method).
    out_dir : path
        Output directory (created).
    quick : bool
        Fewer orders, levels and samples (:func:`comparison_plan`), reference level 4
        and check order 3.
    threads : int or None
        numba threads for every run (default 1: a per-core comparison); None leaves
        numba's setting. Set ``OMP_NUM_THREADS=1`` too for single-threaded BLAS.
    workers : int
        ``method.workers`` of the sampling runs (1: in-process, serial).
    fresh : bool
        Re-run every run instead of reusing ``out_dir/runs/*.npz``.
    mc_seeds : int
        Seeds of :func:`monte_carlo_error_spread` for the Monte Carlo error spread.
    plan : dict, optional
        Override :func:`comparison_plan`.
    progress : callable or None
        Called with one line per finished run.
    """
    import chaospy  # noqa: F401  (imported before any run is timed)
    import numba

    from sssph.driver.sampling import run_sampling
    from sssph.driver.dispatch import run

    out = Path(out_dir)
    (out / "runs").mkdir(parents=True, exist_ok=True)
    base = _base_case(case, dt)
    plan = plan or comparison_plan(quick)
    if quick:
        reference_level, check_order = min(reference_level, 4), min(check_order, 3)
    say = progress or (lambda s: None)
    old_threads = numba.get_num_threads()
    if threads is not None:
        limit = int(numba.config.NUMBA_NUM_THREADS)  # type: ignore[attr-defined]
        numba.set_num_threads(min(int(threads), limit))
    sampling_keys = [f"method.workers={workers}"]

    def solve(label: str, overrides: list[str], sampling: bool,
              keep_coefficients: bool = False) -> dict[str, Any]:
        path = out / "runs" / f"{label}.npz"
        if path.is_file() and not fresh:
            with np.load(path, allow_pickle=False) as d:
                rec = {k: d[k] for k in d.files}
            rec["meta"] = json.loads(str(rec["meta"]))
            return rec
        from sssph.config import load_case

        c = load_case(base, overrides + (sampling_keys if sampling else []))
        t0 = _time.perf_counter()
        if sampling:
            res = run_sampling(c, progress=False, cache_dir=out / ".sssph-cache")
        else:
            res = run(c, progress=False)
        wall = _time.perf_counter() - t0
        ds = res.dataset
        kind = ds.attrs["method"]
        mean_v = "quadrature_mean" if kind == "collocation" else "mean"
        std_v = "quadrature_std" if kind == "collocation" else "std"
        meta = {"label": label, "wall_time_s": wall,
                # a deterministic run is one solve; a Galerkin run is none (its cost is
                # counted in deterministic-solve equivalents)
                "n_solves": float(ds.attrs.get("n_samples", 1.0 if int(ds.sizes["mode"]) == 1
                                               else float("nan"))),
                "n_modes": int(ds.sizes["mode"]), "dt": float(ds.attrs["dt"]),
                "cached_batches": int(ds.attrs.get("cached_batches", 0)),
                "solve_time_s": float(ds.attrs.get("solve_time_s", float("nan")))}
        rec = {"mean": ds[mean_v].values[-1], "std": ds[std_v].values[-1],
               "volume": ds["volume"].values,
               "std_stderr": ds["std_stderr"].values[-1] if "std_stderr" in ds
               else np.full(ds.sizes["particle"], np.nan)}
        if keep_coefficients:
            rec["coefficients"] = ds["coefficients"].values[-1]
            from sssph.output.modes import families_of, multi_index_of

            rec["multi_index"] = multi_index_of(ds)
            rec["families"] = np.array(families_of(ds) or ("hermite",) * rec["multi_index"].shape[1])
        np.savez(path, meta=json.dumps(meta), **rec)
        rec["meta"] = meta
        n_solves = float(meta["n_solves"])      # type: ignore[arg-type]
        solves = f"n_solves {n_solves:g}, " if math.isfinite(n_solves) else ""
        say(f"{label:>24s}: {wall:8.2f} s  ({solves}P {meta['n_modes']})")
        return rec

    try:
        det = [solve(f"deterministic-{k}", ["chaos.order=0"], False) for k in range(3)]
        t_det = float(np.median([d["meta"]["wall_time_s"] for d in det]))
        ref_order = max(1, reference_level - 1)
        ref = solve(f"reference-tensor-{reference_level}-order-{ref_order}",
                    ["method.name=collocation", "method.grid=tensor",
                     f"method.level={reference_level}", f"chaos.order={ref_order}"], True,
                    keep_coefficients=True)
        check = solve(f"galerkin-{check_order}", [f"chaos.order={check_order}"], False)
        runs: list[tuple[str, int, dict[str, Any]]] = []
        for p in plan.get("galerkin", []):
            runs.append(("galerkin", p, solve(f"galerkin-{p}", [f"chaos.order={p}"], False)))
        for grid in ("tensor", "smolyak"):
            for L in plan.get(f"collocation-{grid}", []):
                runs.append((f"collocation-{grid}", L, solve(
                    f"collocation-{grid}-{L}", ["method.name=collocation", f"method.grid={grid}",
                                                f"method.level={L}"], True)))
        for n in plan.get("monte-carlo", []):
            runs.append(("monte-carlo", n, solve(
                f"monte-carlo-{n}", ["method.name=monte-carlo", f"method.samples={n}",
                                     "method.sampling=random"], True)))
    finally:
        if threads is not None:
            numba.set_num_threads(old_threads)

    t_init = base.initial.temperature
    vol = ref["volume"]
    from sssph.uq.chaos.basis import ChaosBasis

    ref_families = tuple(str(f) for f in ref["families"]) if "families" in ref else None
    ref_basis = ChaosBasis.of(ref["multi_index"], ref_families)
    spread = {n: monte_carlo_error_spread(ref["coefficients"], ref_basis, ref["std"], n,
                                          range(10_000, 10_000 + mc_seeds))
              for n in plan.get("monte-carlo", [])}

    def row(method: str, param: int, rec: dict[str, Any]) -> ComparisonRow:
        m = rec["meta"]
        es, em, es2, em2 = _errors(rec["mean"], rec["std"], ref["mean"], ref["std"], vol, t_init)
        n = m["n_solves"] if method != "galerkin" else float("nan")
        q = np.percentile(spread[param], [50, 10, 90]) if method == "monte-carlo" \
            else np.full(3, np.nan)
        return ComparisonRow(method, int(param), m["label"], float(n), float(m["wall_time_s"]),
                             float(m["wall_time_s"]) / t_det, es, em, es2, em2,
                             float(q[0]), float(q[1]), float(q[2]))

    rows = [row(mth, p, r) for mth, p, r in runs]
    if check_order not in plan.get("galerkin", []):
        rows.append(row("galerkin", check_order, check))
    ref_row = ComparisonRow("reference", reference_level, ref["meta"]["label"],
                            ref["meta"]["n_solves"], ref["meta"]["wall_time_s"],
                            ref["meta"]["wall_time_s"] / t_det, 0.0, 0.0, 0.0, 0.0)
    det_row = ComparisonRow("deterministic", 0, "deterministic (mean conductivity)", 1.0,
                            t_det, 1.0, *_errors(det[0]["mean"], det[0]["std"], ref["mean"],
                                                 ref["std"], vol, t_init))
    rows += [ref_row, det_row]

    reach: dict[str, dict[str, dict[str, Any]]] = {}
    families = ["galerkin", "collocation-tensor", "collocation-smolyak", "monte-carlo",
                "monte-carlo (90 % of seeds)"]
    for fam in families:
        src = "monte-carlo" if fam.startswith("monte-carlo") else fam
        fr = [r for r in rows if r.method == src and r.parameter in plan.get(src, [])]
        if not fr:
            continue
        reach[fam] = {}
        for target in TARGETS:
            errs = [r.error_std for r in fr]
            if fam == "monte-carlo":                    # one seed's error scatters
                errs = [r.expected_error_std for r in fr]
            elif src == "monte-carlo":
                errs = [r.expected_error_std_p90 for r in fr]
            nsol = [r.n_solves if src != "galerkin" else r.equivalents for r in fr]
            reach[fam][f"{target:g}"] = cost_to_reach([r.wall_time_s for r in fr], errs, target,
                                                      nsol, mc=src == "monte-carlo")
    meta = {"case": base.name, "resolution": base.domain.resolution,
            "n_particles": int(vol.size), "kl_terms": int(base.conductivity.kl_terms or 0),
            "cov": base.conductivity.std / base.material.conductivity,
            "integrator": "crank-nicolson", "dt": dt, "t_end": base.time.end,
            "reference": f"tensor Gauss-Hermite, {reference_level} points per variable, "
                         f"direct quadrature moments",
            "check": f"Galerkin order {check_order}",
            "reference_vs_check_error_std": _errors(check["mean"], check["std"], ref["mean"],
                                                    ref["std"], vol, t_init)[0],
            "reference_vs_check_error_mean": _errors(check["mean"], check["std"], ref["mean"],
                                                     ref["std"], vol, t_init)[1],
            "deterministic_wall_time_s": t_det, "numba_threads": threads,
            "sampling_workers": workers,
            "OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS"),
            "machine": f"{platform.machine()}, {os.cpu_count()} cores",
            "error_norm": "max over particles at t_end; std relative to max reference std, "
                          "mean relative to max reference temperature rise"}
    comp = Comparison(rows, reach, meta)
    comp.paths = _write(comp, out)
    return comp


# ----------------------------------------------------------------------------- output
_COLOURS = {"galerkin": "C0", "collocation-tensor": "C1", "collocation-smolyak": "C2",
            "monte-carlo": "C3"}
_NAMES = {"galerkin": "Galerkin (order)", "collocation-tensor": "collocation, tensor (level)",
          "collocation-smolyak": "collocation, Smolyak (level)",
          "monte-carlo": "Monte Carlo (samples)"}


def _write(comp: Comparison, out: Path) -> dict[str, Path]:
    paths = {"png": out / "comparison.png", "csv": out / "comparison.csv",
             "json": out / "comparison.json", "md": out / "comparison.md"}
    with open(paths["csv"], "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(ComparisonRow.__dataclass_fields__))
        w.writeheader()
        for r in comp.rows:
            w.writerow(asdict(r))
    paths["json"].write_text(json.dumps({"meta": comp.meta, "rows": [asdict(r) for r in comp.rows],
                                         "reach": comp.reach}, indent=1, default=str))
    paths["md"].write_text(comp.table())
    _figure(comp, paths["png"])
    return paths


def _fmt(x: Any, digits: int = 3) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "–"
    if isinstance(x, float):
        return f"{x:.{digits}g}"
    return str(x)


def _markdown(comp: Comparison) -> str:
    m = comp.meta
    lines = [f"Case `{m['case']}`, resolution {m['resolution']} ({m['n_particles']} particles), "
             f"M = {m['kl_terms']} KL terms, CoV {m['cov']:.2g}; every method: Crank–Nicolson, "
             f"dt = {m['dt']:g} s, errors at t = {m['t_end']:g} s against {m['reference']} "
             f"(vs {m['check']}: std {m['reference_vs_check_error_std']:.2e}, mean "
             f"{m['reference_vs_check_error_mean']:.2e}). One deterministic run: "
             f"{m['deterministic_wall_time_s']:.3g} s. numba threads: {m['numba_threads']}, "
             f"sampling workers: {m['sampling_workers']}, OMP_NUM_THREADS = "
             f"{m['OMP_NUM_THREADS']}.", "",
             "| method | order / level / samples | solves | wall time [s] | solve equivalents "
             "| error std (max) | error mean (max) | error std (L2) | MC error std, 20 seeds: "
             "median [p10, p90] |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in comp.rows:
        lines.append(f"| {r.method} | {r.parameter} | {_fmt(r.n_solves)} | {r.wall_time_s:.3g} | "
                     f"{r.equivalents:.3g} | {r.error_std:.2e} | {r.error_mean:.2e} | "
                     f"{r.error_std_l2:.2e} | " + (
                         f"{r.expected_error_std:.2e} [{r.expected_error_std_p10:.1e}, "
                         f"{r.expected_error_std_p90:.1e}]" if math.isfinite(r.expected_error_std)
                         else "–") + " |")
    lines += ["", "Cost to reach an error in the std field (max norm) of (Galerkin, "
              "collocation: the cheapest run that does; Monte Carlo: n = n_max (e/target)^2 from "
              "the median, or 90th percentile, over seeds of the error e of the largest run):", "",
              "| method | " + " | ".join(f"{t:g}: wall [s] | {t:g}: solves (Galerkin: equivalents)"
                                         for t in TARGETS) + " |",
              "|---|" + "---:|---:|" * len(TARGETS)]
    for fam, d in comp.reach.items():
        cells = []
        for t in TARGETS:
            v = d[f"{t:g}"]
            mark = " (extrapolated)" if v["extrapolated"] else (
                " (not reached)" if v["cost_s"] is None else "")
            cells += [_fmt(v["cost_s"]) + mark, _fmt(v["n_solves"])]
        lines.append(f"| {fam} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _figure(comp: Comparison, path: Path) -> None:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(11, 8.5), layout="constrained")
    axes = fig.subplots(2, 2, sharey="row")
    fams = [f for f in _COLOURS if any(r.method == f for r in comp.rows)]
    for j, xkey in enumerate(("wall_time_s", "equivalents")):
        for i, ekey in enumerate(("error_std", "error_mean")):
            ax = axes[i, j]
            for fam in fams:
                rs = sorted([r for r in comp.rows if r.method == fam], key=lambda r: r.parameter)
                rs = [r for r in rs if getattr(r, ekey) > 0]
                x = [r.n_solves if (xkey == "equivalents" and fam != "galerkin") else
                     getattr(r, xkey) for r in rs]
                y = [getattr(r, ekey) for r in rs]
                ax.loglog(x, y, "o-", color=_COLOURS[fam], label=_NAMES[fam])
                for xx, yy, r in zip(x, y, rs):
                    ax.annotate(str(r.parameter), (xx, yy), textcoords="offset points",
                                xytext=(4, 4), fontsize=7, color=_COLOURS[fam])
                if fam == "monte-carlo" and ekey == "error_std":
                    ye = np.array([r.expected_error_std for r in rs])
                    lo = ye - np.array([r.expected_error_std_p10 for r in rs])
                    hi = np.array([r.expected_error_std_p90 for r in rs]) - ye
                    ax.errorbar(x, ye, yerr=[lo, hi], fmt="s:", color=_COLOURS[fam], ms=3,
                                capsize=3, label="Monte Carlo, median and 10-90 % of 20 seeds")
            for t in TARGETS:
                ax.axhline(t, color="0.5", lw=0.8, ls="--")
            ax.grid(True, which="major", alpha=0.3)
            ax.set_xlabel("wall time [s]" if xkey == "wall_time_s" else
                          "deterministic-solve equivalents (Galerkin: wall / one run)")
            if j == 0:
                ax.set_ylabel("relative max error in " + ("std" if ekey == "error_std"
                                                          else "mean") + f" at t = "
                              f"{comp.meta['t_end']:g} s")
    # one legend below the panels, where it covers no point
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, fontsize=8, loc="outside lower center", ncols=len(labels))
    fig.suptitle(f"{comp.meta['case']}: {comp.meta['n_particles']} particles, "
                 f"M = {comp.meta['kl_terms']}, CoV {comp.meta['cov']:.2g}, Crank–Nicolson "
                 f"dt = {comp.meta['dt']:g} s for all methods", fontsize=10)
    fig.savefig(path, dpi=120)
