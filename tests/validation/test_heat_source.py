"""A uniform volumetric heat source (source.power_density): an insulated plate heats at
exactly q/ρc everywhere (heat content exact), and a slab between two cold walls reaches
the exact parabola T = T_w + q (L²/4 − x²) / 2k at second order in the max norm."""

import numpy as np
import pytest

import sssph

Q = 2.0e6                       # W/m^3
RHO_C = 7850.0 * 490.0


def _insulated(extra=()):
    sides = [f"boundary.{s}={{type='neumann', heat_flux=0.0}}"
             for s in ("left", "right", "bottom", "top")]
    return sssph.run("paper-dirichlet", ["domain.resolution=16", "time.end=30",
                                         "time.output_interval=10", f"source.power_density={Q}",
                                         *sides, *extra], progress=False).dataset


@pytest.mark.parametrize("extra", [(), ("conductivity.std=0",)])
def test_an_insulated_plate_heats_at_q_over_rho_c_everywhere(extra):
    ds = _insulated(extra)
    t = ds["time"].values
    want = 20.0 + Q * t / RHO_C                                   # 20 °C at the start
    np.testing.assert_allclose(ds["mean"].values, want[:, None] + 0 * ds["mean"].values,
                               rtol=1e-12)
    # the source is deterministic: no variance appears in a uniform state
    assert float(ds["std"].values.max()) < 1e-9 * want.max()
    heat = (ds["volume"].values * RHO_C * ds["mean"].values).sum(axis=1)
    np.testing.assert_allclose(heat - heat[0], Q * 0.01 * t, rtol=1e-12, atol=1e-6)


def test_a_slab_reaches_the_exact_parabola_at_second_order():
    k, L = 50.0, 0.1
    errs = []
    ns = (10, 20, 40)
    for n in ns:
        ds = sssph.run("paper-dirichlet", [
            f"domain.resolution={n}", "conductivity.std=0", f"source.power_density={Q}",
            "boundary.left={type='dirichlet', temperature=20.0}",
            "boundary.right={type='dirichlet', temperature=20.0}",
            "boundary.bottom={type='neumann', heat_flux=0.0}",
            "boundary.top={type='neumann', heat_flux=0.0}",
            'time.integrator="backward-euler"', "time.dt=100", "time.end=4000",
            "time.output_interval=4000"], progress=False).dataset
        x = ds["position"].values[:, 0]
        exact = 20.0 + Q * (L * L / 4 - x * x) / (2 * k)
        errs.append(np.abs(ds["mean"].values[-1] - exact).max())
    slope = -np.polyfit(np.log(ns), np.log(errs), 1)[0]
    assert slope > 1.8, (errs, slope)
