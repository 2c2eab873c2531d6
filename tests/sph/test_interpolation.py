"""The linearly corrected SPH interpolation at arbitrary points
(:func:`sssph.sph.interpolation.interpolation_matrix`): exact for linear fields at
every point of the plate, corners and walls included; second order for a smooth field
in the max norm over points that reach the walls; and independent of the particle
order."""

import numpy as np
import pytest

from sssph.sph.interpolation import interpolation_matrix
from sssph.sph.particles import lattice


def _plate(n, ratio=1.3):
    return lattice((0.1, 0.1), n, smoothing_ratio=ratio)


def _points(rng, k=200):
    """Random points over the whole closed plate, plus its corners and edge midpoints."""
    edge = [[-0.05, -0.05], [0.05, 0.05], [-0.05, 0.05], [0.05, -0.05], [0.0, 0.05],
            [-0.05, 0.0], [0.0, 0.0]]
    return np.vstack([rng.uniform(-0.05, 0.05, (k, 2)), edge])


def test_linear_fields_are_exact_everywhere():
    p = _plate(20)
    pts = _points(np.random.default_rng(3))
    phi = interpolation_matrix(pts, p.positions, p.volumes, p.h)
    for f in (lambda x: np.full(len(x), 7.0), lambda x: 3.0 + 40.0 * x[:, 0] - 25.0 * x[:, 1]):
        np.testing.assert_allclose(phi @ f(p.positions), f(pts), rtol=0, atol=1e-11)


def test_a_smooth_field_converges_at_second_order_in_the_max_norm():
    def f(x):
        return np.sin(30.0 * x[:, 0] + 0.3) * np.cos(20.0 * x[:, 1])

    pts = _points(np.random.default_rng(5))
    ns = np.array([16, 32, 64])
    err = []
    for n in ns:
        p = _plate(int(n))
        phi = interpolation_matrix(pts, p.positions, p.volumes, p.h)
        err.append(np.abs(phi @ f(p.positions) - f(pts)).max())
    slope = -np.polyfit(np.log(ns), np.log(err), 1)[0]
    assert slope > 1.8, (err, slope)


def test_the_particle_order_changes_nothing():
    p = _plate(18)
    pts = _points(np.random.default_rng(7), 50)
    perm = np.random.default_rng(1).permutation(p.n)
    a = interpolation_matrix(pts, p.positions, p.volumes, p.h)
    b = interpolation_matrix(pts, p.positions[perm], p.volumes[perm], p.h)
    values = np.random.default_rng(2).normal(size=p.n)
    np.testing.assert_allclose(a @ values, b @ values[perm], rtol=0, atol=1e-13)


def test_a_point_far_outside_is_refused():
    p = _plate(10)
    with pytest.raises(ValueError, match="too few particles"):
        interpolation_matrix(np.array([[0.2, 0.0]]), p.positions, p.volumes, p.h)
