"""The time-stepping schemes as data and the one loop that advances them
(:mod:`sssph.solvers.timestepping`), against dense references of the same equations."""

import dataclasses

import numpy as np
import pytest
import scipy.linalg as sla

from sssph.config import load_case
from sssph.driver.problem import build_problem
from sssph.solvers.timestepping import (INTEGRATORS, Integrator, IntegratorState, Scheme,
                                        get_integrator, integrate)

NAMES = ("predictor-corrector", "crank-nicolson", "backward-euler")


@pytest.fixture(scope="module", params=["arithmetic", "neighbour"])
def small(request):
    """A small stochastic problem (N = 64, P = 10, padded to 16 lanes), symmetric (PCG) or not (GMRES), with its
    dense M (diagonal), G and s."""
    case = load_case("paper-dirichlet", ["domain.resolution=8", "conductivity.kl_terms=3",
                                         f"sph.conductivity_mean={request.param}"])
    op = build_problem(case).operator
    n, P = op.n, op.P
    G = np.empty((n * P, n * P))
    e = np.zeros((n, P))
    for j in range(n * P):
        e.flat[j] = 1.0
        G[:, j] = op.apply(e).ravel()
        e.flat[j] = 0.0
    M = (op.rho_c[:, None] * op.norms[None, :]).ravel()
    T0 = np.zeros((n, P))
    T0[:, 0] = case.initial.temperature
    return op, M, G, op.source.ravel(), T0


def test_registry_is_data():
    assert tuple(INTEGRATORS) == NAMES
    for name, scheme in INTEGRATORS.items():
        assert isinstance(scheme, Scheme) and scheme.name == name
        assert get_integrator(name) is scheme
        integ: Integrator = scheme              # the protocol callers type against
        assert integ.explicit == (not scheme.theta)
    assert get_integrator("predictor-corrector").explicit
    assert not get_integrator("crank-nicolson").explicit
    assert not get_integrator("backward-euler").explicit
    assert [INTEGRATORS[n].order for n in NAMES] == [2, 2, 1]
    with pytest.raises(dataclasses.FrozenInstanceError):
        get_integrator("crank-nicolson").theta = 1.0          # type: ignore[misc]
    with pytest.raises(ValueError, match="allowed: backward-euler, crank-nicolson"):
        get_integrator("rk4")


@pytest.mark.parametrize("kw, match", [
    ({}, "not both or neither"),
    ({"stages": (1.0,), "theta": 1.0}, "not both or neither"),
    ({"stages": (0.5, 0.5)}, "full step"),
    ({"theta": 0.3}, r"not in \[1/2, 1\]"),
    ({"theta": 1.0, "startup": 2}, "startup \\* theta = 1"),
    ({"stages": (1.0,), "startup": 1}, "startup \\* theta = 1"),
    ({"theta": 0.5, "extrapolation": 0}, "extrapolation"),
])
def test_inconsistent_schemes_are_refused(kw, match):
    with pytest.raises(ValueError, match=match):
        Scheme("x", order=1, **kw)


def _stages_reference(c, M, G, s, T, h, n_steps):
    for _ in range(n_steps):
        Y = T
        for ci in c:
            Y = T + ci * h * (G @ Y + s) / M
        T = Y
    return T


def _theta_reference(theta, M, G, s, T, h, n_steps, n_start=0, m=1):
    def solve(T, th, ex, hs):
        return sla.solve(np.diag(M) - th * G, M * T + ex * (G @ T) + hs * s)

    for k in range(n_steps):
        if k < n_start:
            for _ in range(m):
                T = solve(T, h / m, 0.0, h / m)
        else:
            T = solve(T, theta * h, (1 - theta) * h, h)
    return T


@pytest.mark.parametrize("stages", [(0.5, 1.0), (1.0,), (0.25, 1 / 3, 0.5, 1.0),
                                    (0.2, 0.4, 0.6, 0.8, 1.0)])
def test_explicit_stages_match_their_equations(small, stages):
    """Any number of stages (the scratch states alternate from three on)."""
    op, M, G, s, T0 = small
    times = np.array([0.0, 2.0, 4.0])
    out = integrate(Scheme("test", order=1, stages=stages), op, T0, times, 0.2)
    ref = _stages_reference(stages, M, G, s, T0.ravel(), 0.2, 20)
    assert out.n_steps == 20 and out.iterations.size == 0
    np.testing.assert_allclose(out.snapshots[-1].ravel(), ref, rtol=1e-12, atol=1e-10)


@pytest.mark.parametrize("theta, startup, startup_steps, n_start", [
    (0.5, 2, 4, 2), (0.5, 2, 0, 0), (0.5, 2, 100, 5), (1.0, 0, 4, 0), (0.75, 0, 4, 0),
    (1.0, 1, 2, 2)])
def test_theta_steps_match_their_equations(small, theta, startup, startup_steps, n_start):
    """The θ-step, the Rannacher start (capped at one output interval) and a θ that no
    registered scheme uses."""
    op, M, G, s, T0 = small
    times = np.array([0.0, 5.0, 10.0])
    scheme = Scheme("test", order=1, theta=theta, startup=startup)
    out = integrate(scheme, op, T0, times, 1.0, tolerance=1e-13,
                    startup_steps=startup_steps)
    ref = _theta_reference(theta, M, G, s, T0.ravel(), 1.0, 10, n_start, startup or 1)
    n_solves = 10 + n_start * ((startup or 1) - 1)
    assert out.iterations.size == n_solves
    np.testing.assert_allclose(out.snapshots[-1].ravel(), ref, rtol=1e-10, atol=1e-8)


class _Recorder:
    def __init__(self, at):
        self.at, self.steps, self.times, self.state = at, [], [], None

    def after_step(self, step, time, T, state):
        self.steps.append(step)
        self.times.append(time)
        if step == self.at:
            s = state()
            self.state = IntegratorState(
                s.step, s.time, s.T.copy(), tuple((t, h.copy()) for t, h in s.history),
                s.snapshots.copy(), s.iterations.copy(), s.integrator)


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("at", [1, 3, 7])
def test_restart_is_bit_identical(small, name, at):
    """Restarting inside the start-up, after it, and at an output time."""
    op, _, _, _, T0 = small
    times = np.array([0.0, 3.5, 7.0])
    dt = 0.5 if get_integrator(name).explicit else 1.0
    rec, ticks = _Recorder(at), []
    full = get_integrator(name).integrate(op, T0, times, dt, control=rec,
                                          progress=ticks.append)
    assert rec.steps == list(range(1, full.n_steps + 1)) and ticks == [1] * full.n_steps
    np.testing.assert_allclose(rec.times, full.dt * np.arange(1, full.n_steps + 1),
                               rtol=1e-14)
    st = rec.state
    assert st.integrator == name and st.step == at and st.T.shape == T0.shape
    # the implicit schemes keep the last extrapolation - 1 = 3 states (one per solve)
    assert len(st.history) == min(st.iterations.size, 3)
    assert st.snapshots.shape[0] == at // (full.n_steps // 2) + 1
    again = get_integrator(name).integrate(op, T0, times, dt, start=st)
    assert np.array_equal(again.snapshots, full.snapshots)
    assert np.array_equal(again.iterations, full.iterations)
    other = NAMES[(NAMES.index(name) + 1) % 3]
    with pytest.raises(ValueError, match="comes from the"):
        get_integrator(other).integrate(op, T0, times, dt, start=st)


def test_outputs_and_step_counts(small):
    op, _, _, _, T0 = small
    out = get_integrator("backward-euler").integrate(op, T0, np.array([0.0, 2.5, 5.0]), 1.0)
    assert out.n_steps == 6 and out.dt == pytest.approx(5 / 6)
    assert out.snapshots.shape == (3,) + T0.shape and np.array_equal(out.snapshots[0], T0)
    none = get_integrator("crank-nicolson").integrate(op, T0, np.array([0.0]), 1.0)
    assert none.n_steps == 0 and none.snapshots.shape == (1,) + T0.shape
