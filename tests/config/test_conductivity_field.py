"""``material.conductivity_field``: a deterministic k(x) from a file of points and values.

Read back exactly at the particles it names, linear in between; a steady 1-D profile
through a linearly varying k converges at second order to the exact logarithmic one;
bad files are refused in one line naming the key, with nothing written."""

import math

import numpy as np
import pytest

import sssph
from sssph.cli import main
from sssph.driver.plain import write_field
from sssph.driver.problem import build_problem


def _positions(keys):
    return build_problem("paper-dirichlet", keys).particles.positions


def test_the_file_is_read_exactly_at_its_points_and_linearly_between(tmp_path):
    keys = ["domain.resolution=10", "conductivity.std=0"]
    pos = _positions(keys)
    rng = np.random.default_rng(5)
    k = 40.0 + 20.0 * rng.random(pos.shape[0])
    prob = build_problem("paper-dirichlet", keys + [
        f"material.conductivity_field={write_field(str(tmp_path / 'k.csv'), pos, k)!r}"])
    assert np.array_equal(prob.kappa[:, 0], k)
    # a linear field on a coarser set of points (blank-separated, a comment, no header)
    # is reproduced to rounding at every particle, inside the points' hull and outside
    g = np.linspace(-0.06, 0.06, 7)
    pts = [(float(x), float(y)) for x in g for y in g]
    path = tmp_path / "k.txt"
    path.write_text("# x y k\n" + "\n".join(f"{x!r} {y!r} {50 + 100 * x - 80 * y!r}"
                                            for x, y in pts))
    prob = build_problem("paper-dirichlet", keys + [f"material.conductivity_field={str(path)!r}"])
    exact = 50 + 100 * prob.particles.positions[:, 0] - 80 * prob.particles.positions[:, 1]
    np.testing.assert_allclose(prob.kappa[:, 0], exact, rtol=1e-13)


def test_a_linear_conductivity_gives_the_logarithmic_steady_profile(tmp_path):
    """-d/dx(k dT/dx) = 0 with k = k0 (1 + a x'), T(-L/2) = 100, T(L/2) = 20:
    T = 100 + (20 - 100) ln(1 + a x') / ln(1 + a L), x' = x + L/2 (exact). Max-norm
    errors at resolution 20, 40, 80 (k varies threefold across): 0.109, 0.030, 0.0079 K,
    fitted order 1.90, local orders 1.86 and 1.93 (rising to 2)."""
    L, a = 0.1, 20.0                       # k from 50 to 150 W/(m K)
    walls = ['boundary.left={type="dirichlet",temperature=100.0}',
             'boundary.right={type="dirichlet",temperature=20.0}',
             'boundary.top={type="neumann",heat_flux=0.0}',
             'boundary.bottom={type="neumann",heat_flux=0.0}']
    errors, dxs = [], []
    for res in (20, 40, 80):
        keys = [f"domain.resolution={res}", "conductivity.std=0", "chaos.order=0"] + walls
        pos = _positions(keys)
        k = 50.0 * (1 + a * (pos[:, 0] + L / 2))
        f = write_field(str(tmp_path / f"k{res}.csv"), pos, k)
        prob = build_problem("paper-dirichlet", keys + [f"material.conductivity_field={f!r}"])
        T = prob.operator.steady_state()[:, 0]
        xp = prob.particles.positions[:, 0] + L / 2
        exact = 100.0 - 80.0 * np.log1p(a * xp) / math.log1p(a * L)
        errors.append(np.abs(T - exact).max())
        dxs.append(L / res)
    order = np.polyfit(np.log(dxs), np.log(errors), 1)[0]
    local = np.log(np.array(errors[:-1]) / errors[1:]) / math.log(2)
    assert order > 1.85 and local[-1] > local[0] and local[-1] > 1.9, (errors, order)


@pytest.mark.parametrize("content,message", [
    (None, "cannot be read: No such file or directory"),
    ("x,y,k\n0.0,0.0\n", "line 2: expected 3 columns (x, y, value) on a 2-D domain, got 2"),
    ("x,y,k\n0.0,0.0,50\n0.0,0.0,60\n", "gives a point twice"),
    ("x,y,k\n0.0,0.0,-5\n", "every conductivity must be > 0, got -5"),
    ("x,y,k\n0.0,0.0,nan\n", "holds a value that is not a finite number"),
    ("x,y,k\n0.0,0.0,50\nfoo,bar,baz\n", "line 3: expected numbers"),
    ("# only a comment\n", "holds no points"),
])
def test_a_bad_field_file_is_one_line_naming_the_key(tmp_path, capsys, content, message):
    path = tmp_path / "k.csv"
    if content is not None:
        path.write_text(content)
    out = tmp_path / "out"
    rc = main(["run", "--out", str(out), "--set", "conductivity.std=0", "--set",
               f"material.conductivity_field={str(path)!r}", "-q"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1, err
    assert err[0].startswith("sssph: error: case key 'material.conductivity_field': ")
    assert message in err[0], err[0]
    assert not out.exists()


def test_a_field_is_deterministic(tmp_path, capsys):
    path = tmp_path / "k.csv"
    path.write_text("x,y,k\n0,0,50\n")
    rc = main(["run", "--out", str(tmp_path / "o"), "--set",
               f"material.conductivity_field={str(path)!r}", "-q"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and "conductivity.std = 0" in err and "\n" not in err


def test_a_relative_path_is_taken_from_the_case_files_folder(tmp_path):
    (tmp_path / "k.csv").write_text("x,y,k\n0,0,75.0\n")
    case = tmp_path / "case.toml"
    case.write_text('[domain]\nresolution = 10\n[material]\nconductivity_field = "k.csv"\n'
                    '[conductivity]\nstd = 0.0\n')
    ds = sssph.run(str(case), ["time.end=15"], progress=False).dataset
    np.testing.assert_array_equal(ds["conductivity_mean"].values, 75.0)
