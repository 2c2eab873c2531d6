"""Result.grid / lattice_grid: a lattice run's particle variable on its (y, x) grid,
checked against the particle positions (particles are stored in Morton order, so a plain
reshape would scramble them)."""

import numpy as np
import pytest

import sssph
from sssph.output.dataset import lattice_grid


@pytest.fixture(scope="module")
def result():
    return sssph.run("paper-dirichlet", ["domain.resolution=12", "time.end=15",
                                         "chaos.order=1"], progress=False)


def test_grid_places_every_particle_at_its_position(result):
    ds = result.dataset
    g = result.grid("mean", time=15.0)
    assert g.dims == ("y", "x") and g.shape == (12, 12)
    pos = ds["position"].values
    mean = ds["mean"].isel(time=-1).values
    for i in range(ds.sizes["particle"]):
        v = g.sel(x=pos[i, 0], y=pos[i, 1], method="nearest")
        assert float(v.x) == pytest.approx(pos[i, 0]) and float(v.y) == pytest.approx(pos[i, 1])
        assert float(v) == mean[i]
    assert np.all(np.diff(g.x.values) > 0) and np.all(np.diff(g.y.values) > 0)
    # not the order of a plain reshape: the storage order is not row-major
    assert not np.array_equal(g.values, mean.reshape(12, 12))


def test_grid_keeps_the_other_dimensions_first(result):
    g = result.grid("coefficients")
    assert g.dims == ("time", "mode", "y", "x")
    np.testing.assert_array_equal(g.isel(time=-1, mode=0).values,
                                  result.grid("mean", time=15.0).values)


def test_grid_refuses_what_it_cannot_do(result):
    with pytest.raises(ValueError, match="not an output time"):
        result.grid("mean", time=7.0)
    with pytest.raises(ValueError, match="not a particle variable"):
        result.grid("time")
    ds = result.dataset.isel(particle=slice(0, 100))
    with pytest.raises(ValueError, match="not a full"):
        lattice_grid(ds, "mean")
