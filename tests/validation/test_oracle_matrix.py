"""The independent-oracle matrix (issue 26, item 5): the Galerkin mean and std of every
kind of random input, in combination with every wall kind, both kinds of scheme and
three kinds of domain, against a Gauss quadrature of **plain deterministic runs** whose
inputs are ordinary numbers in the case (``--set`` values, and for a random
conductivity a ``material.conductivity_field`` file). No chaos code takes part in the
reference: no basis, coupling, change of variables, sample operator or batch.

Factors and levels:

* input (10): the KL conductivity field, Gaussian and lognormal (M = 1); a wall
  temperature, a wall heat flux, a film coefficient, an ambient temperature, the initial
  temperature, the heat source, the density, the specific heat;
* wall kind (3) of the second wall: Dirichlet, Neumann (a heat flux out), convection;
* scheme (2): explicit (predictor–corrector) or implicit (Crank–Nicolson);
* domain (3): the rectangle, an annulus (curved walls, interpolated ghosts), a 3-D box;
* the scalar input's distribution (3): Gaussian, uniform, lognormal.

The design (30 rows): every (input a, wall kind b) pair once, with the scheme
(a + b) mod 2, the domain (a + b) mod 3 and the distribution (a + 2b) mod 3. It covers
every pair of levels of any two factors: input × wall exactly; input × scheme,
input × domain, input × distribution, wall × scheme, wall × domain, wall ×
distribution through b or a running over all values; scheme × domain because
(s mod 2, s mod 3) over s = a + b ∈ [0, 11] takes all six values (s mod 6).

Each case has two walls: the first (the rectangle's and box's left face, the annulus's
inner circle) carries the random input when it is a wall input (a Dirichlet,
Neumann or convection wall of its own), and is a Dirichlet wall at 100 °C otherwise;
the second (right face, outer circle) is of the row's wall kind; the rest are
insulated. The chaos order is 5 (converged: the truncation is below 1e-5 of the std at
these spreads, CoV 10–20 %), the quadrature 8 Gauss points in the input's own germ
(Hermite for Gaussian and lognormal, Legendre for uniform). Measured over the 30 rows,
relative to the largest std, at every particle and output time: the largest std error
1.5e-6 (specific heat, Dirichlet, Crank–Nicolson, rectangle, Gaussian), the largest
mean error 1.9e-9; the bound kept is 1e-5. With the defect of item 1 put back (the
convection levers applied with diag E[Ψ²] in a random heat capacity's variables) the
rows of a random density or specific heat with a convection wall fail: std errors
0.206 and 0.053.

On the rectangle and the box the conductivity field of a plain run is the test's own
analytic KL term (the largest eigenpair of the separable exponential covariance, from
its transcendental equation, docs/theory.md), so the KL is checked as well; on the
annulus the numerical KL's term from results.nc is the field (the Nyström KL is checked
on its own in tests/uq/randomfield).
"""

import math

import numpy as np
import pytest
from scipy.optimize import brentq

import sssph
from sssph.driver.plain import write_field

INPUTS = ("kl-gaussian", "kl-lognormal", "wall-temperature", "heat-flux", "film",
          "ambient", "initial", "source", "density", "specific-heat")
WALLS = ("dirichlet", "neumann", "convection")
SCHEMES = ("predictor-corrector", "crank-nicolson")
DOMAINS = ("rectangle", "annulus", "box")
DISTRIBUTIONS = ("gaussian", "uniform", "lognormal")

#: (mean, std) of each scalar input
MOMENTS = {"wall-temperature": (100.0, 10.0), "heat-flux": (5e4, 5e3), "film": (500.0, 80.0),
           "ambient": (100.0, 10.0), "initial": (40.0, 5.0), "source": (1e6, 1e5),
           "density": (7850.0, 785.0), "specific-heat": (490.0, 49.0)}
KL_STD = {"kl-gaussian": 5.0, "kl-lognormal": 10.0}
K_MEAN = 50.0
NODES = 8
ORDER = 5


def design():
    """The 30 rows (input, wall, scheme, domain, distribution) of the covering design."""
    rows = []
    for a, inp in enumerate(INPUTS):
        for b, wall in enumerate(WALLS):
            rows.append((inp, wall, SCHEMES[(a + b) % 2], DOMAINS[(a + b) % 3],
                         DISTRIBUTIONS[(a + 2 * b) % 3]))
    return rows


def test_the_design_covers_every_pair():
    rows = design()
    levels = (INPUTS, WALLS, SCHEMES, DOMAINS, DISTRIBUTIONS)
    for i in range(5):
        for j in range(i + 1, 5):
            seen = {(r[i], r[j]) for r in rows}
            assert len(seen) == len(levels[i]) * len(levels[j]), (i, j)


# ----------------------------------------------------------------------------- the cases
def _names(domain):
    return ("inner", "outer") if domain == "annulus" else ("left", "right")


def _domain(domain):
    if domain == "rectangle":
        return ["domain.resolution=10"]
    if domain == "box":
        return ["domain.size=[0.1, 0.1, 0.08]", "domain.resolution=8",
                "conductivity.correlation_length=[0.1, 0.1, 0.1]"]
    return ['domain.shape="annulus"', "domain.radius=0.05", "domain.inner_radius=0.02",
            "domain.resolution=16", 'conductivity.kl_method="numerical"']


def _uncertain(mean, std, dist):
    return f"{{mean={mean!r},std={std!r},distribution='{dist}'}}"


def _walls(inp, wall, domain, value):
    """The two walls' tables; ``value`` is the random input's table or number."""
    first, second = _names(domain)
    if inp == "wall-temperature":
        w1 = f"{{type='dirichlet',temperature={value}}}"
    elif inp == "heat-flux":
        w1 = f"{{type='neumann',heat_flux={value}}}"
    elif inp == "film":
        w1 = f"{{type='convection',heat_transfer_coefficient={value},ambient_temperature=100.0}}"
    elif inp == "ambient":
        w1 = f"{{type='convection',heat_transfer_coefficient=500.0,ambient_temperature={value}}}"
    else:
        w1 = "{type='dirichlet',temperature=100.0}"
    w2 = {"dirichlet": "{type='dirichlet',temperature=20.0}",
          "neumann": "{type='neumann',heat_flux=-2e4}",
          "convection": "{type='convection',heat_transfer_coefficient=200.0,"
                        "ambient_temperature=20.0}"}[wall]
    keys = [f"boundary.{first}={w1}", f"boundary.{second}={w2}"]
    if domain != "annulus":     # the rectangle's (and box's) other faces: insulated
        faces = ("bottom", "top") + (("back", "front") if domain == "box" else ())
        keys += [f"boundary.{f}={{type='neumann',heat_flux=0.0}}" for f in faces]
    return keys


def _scalar_key(inp, domain):
    first = _names(domain)[0]
    return {"initial": "initial.temperature", "source": "source.power_density",
            "density": "material.density", "specific-heat": "material.specific_heat"
            }.get(inp)


def _keys(row, value):
    """The case's overrides with the random input's ``value`` (a table or a number;
    None for a KL input)."""
    inp, wall, scheme, domain, _ = row
    dt = 0.25 if scheme == "predictor-corrector" else 0.5
    keys = ["time.end=20", "time.output_interval=10", f"time.integrator={scheme}",
            f"time.dt={dt}", "time.tolerance=1e-12", "output.formats=[]",
            f"material.conductivity={K_MEAN}", "conductivity.std=0.0",
            "initial.temperature=40.0"] + _domain(domain)
    wall_value = value if inp in ("wall-temperature", "heat-flux", "film", "ambient") \
        else None
    keys += _walls(inp, wall, domain, wall_value)
    key = _scalar_key(inp, domain)
    if key is not None and value is not None:
        keys.append(f"{key}={value}")
    return keys


# ------------------------------------------------------------------ the reference's parts
def _germ_rule(dist):
    """Nodes and weights (summing to 1) of the germ of a Gaussian/lognormal (Hermite) or
    uniform (Legendre, on [-1, 1]) input."""
    if dist == "uniform":
        x, w = np.polynomial.legendre.leggauss(NODES)
    else:
        x, w = np.polynomial.hermite_e.hermegauss(NODES)
    return x, w / w.sum()


def _value(dist, mean, std, x):
    """The input's value at germ x (the distributions' definitions, docs/case-reference)."""
    if dist == "gaussian":
        return mean + std * x
    if dist == "uniform":
        return mean + math.sqrt(3.0) * std * x
    s2 = math.log1p((std / mean) ** 2)
    return math.exp(math.log(mean) - s2 / 2 + math.sqrt(s2) * x)


def _kl_1d(a, b):
    """The largest eigenpair of exp(-|x - y| / b) on [-a, a] (unit variance): the cosine
    family's first root of 1/b - ω tan(ω a) = 0 in (0, π/(2a))."""
    c = 1.0 / b
    w = brentq(lambda w: c - w * math.tan(w * a), 1e-12, math.pi / (2 * a) - 1e-12,
               xtol=1e-15)
    lam = 2 * c / (w * w + c * c)
    norm = math.sqrt(a + math.sin(2 * w * a) / (2 * w))
    return lam, lambda x: np.cos(w * x) / norm


def _kl_term(domain, positions, std):
    """√λ₁ φ₁ at the positions: the product of the 1-D pairs of the box, times std."""
    box = (0.1, 0.1) if domain == "rectangle" else (0.1, 0.1, 0.08)
    term = np.full(positions.shape[0], std)
    for axis, L in enumerate(box):
        lam, phi = _kl_1d(L / 2, 0.1)
        term = term * math.sqrt(lam) * phi(positions[:, axis])
    return term


@pytest.mark.parametrize("row", design(), ids=["-".join(r) for r in design()])
def test_the_oracle_matrix(row, tmp_path):
    inp, wall, scheme, domain, dist = row
    kl = inp.startswith("kl-")
    if kl:
        std = KL_STD[inp]
        table = None
        law = "lognormal" if inp == "kl-lognormal" else "gaussian"
        stoch = [f"conductivity.std={std}", "conductivity.kl_terms=1",
                 f"conductivity.distribution={law}"]
        dist = "gaussian"                         # the KL germ is standard normal
    else:
        mean, std = MOMENTS[inp]
        table = _uncertain(mean, std, dist)
        stoch = []
    res = sssph.run({"name": "oracle"}, _keys(row, table) + stoch +
                    [f"chaos.order={ORDER}"], progress=False).dataset
    x, w = _germ_rule(dist)
    runs = []
    pos = res["position"].values
    if kl:
        if domain == "annulus":
            term = res["kl_terms"].values[:, 0]
        else:
            term = _kl_term(domain, pos, 1.0)
            got = res["kl_terms"].values[:, 0]
            field_std = std if inp == "kl-gaussian" else math.sqrt(math.log1p(
                (std / K_MEAN) ** 2))
            # the run's KL term is the analytic one (up to its sign)
            sign = np.sign(got @ term)
            np.testing.assert_allclose(got, sign * field_std * term, rtol=1e-9,
                                       atol=1e-12 * field_std)
            term = field_std * term
    for n, xn in enumerate(x):
        keys = _keys(row, None if kl else repr(_value(dist, mean, std, float(xn))))
        if kl:
            if inp == "kl-gaussian":
                k = K_MEAN + term * xn
            else:
                s2 = math.log1p((std / K_MEAN) ** 2)
                k = np.exp(math.log(K_MEAN) - s2 / 2 + term * xn)
            keys.append("material.conductivity_field="
                        + repr(write_field(str(tmp_path / f"k{n}.csv"), pos, k)))
        plain = sssph.run({"name": "oracle"}, keys + ["chaos.order=0"], progress=False)
        runs.append(plain.dataset["mean"].values)
    runs = np.array(runs)                                # (node, time, particle)
    mean_ref = np.einsum("q,qtn->tn", w, runs)
    std_ref = np.sqrt(np.einsum("q,qtn->tn", w, (runs - mean_ref) ** 2))
    scale = std_ref.max()
    assert scale > 1e-3, scale                           # the input does something
    e_mean = np.abs(res["mean"].values - mean_ref).max() / scale
    e_std = np.abs(res["std"].values - std_ref).max() / scale
    assert e_mean < 1e-5 and e_std < 1e-5, (e_mean, e_std)
