"""Helpers shared by the tests of case files run through the command line (shapes, 3-D)
and of the operator's backends against the sparse reference."""

import numpy as np

from sssph.cli import main

#: The material and time tables of a short implicit run.
BASE = """
[material]
conductivity = 50.0
[time]
end = 2.0
output_interval = 1.0
integrator = "crank-nicolson"
"""


def run_case(capsys, tmp_path, domain, boundary="", conductivity="std = 0.0", extra=""):
    """``sssph run`` on a case file of these tables (and BASE): (exit status, stderr lines,
    output directory)."""
    case = tmp_path / "case.toml"
    case.write_text(f"[domain]\n{domain}\n{BASE}\n[conductivity]\n{conductivity}\n"
                    f"{extra}\n{boundary}\n")
    out = tmp_path / "out"
    rc = main(["run", str(case), "--out", str(out), "--quiet"])
    return rc, capsys.readouterr().err.splitlines(), out


def assert_fused_matches_reference(op, rtol=1e-13):
    """One fused pass of ``op`` with every epilogue term (cx, X, xs, xp, gs, gp, cs)
    against the scipy matrices Σ_k (L_k T) C_k and the sources, to ``rtol`` of the max."""
    rng = np.random.default_rng(1)
    T, X = rng.standard_normal((2, op.n, op.P))
    xs, gs = rng.random((2, op.n))
    xp, gp = rng.random((2, op.P))
    for cs in (0.0, 0.7, 1.0):
        out = np.empty_like(T)
        op.fused(T, out, cx=0.3, X=X, xs=xs, xp=xp, gs=gs, gp=gp, cs=cs)
        ref = 0.3 * xs[:, None] * xp[None, :] * X + gs[:, None] * gp[None, :] * (
            op._apply_reference(T) + cs * op.source)
        assert np.abs(out - ref).max() <= rtol * np.abs(ref).max()
