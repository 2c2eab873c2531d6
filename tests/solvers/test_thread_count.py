"""No result depends on the number of threads (issue 32, item 2): every reduction of the
kernels (the fused operator's Σ X ⊙ out, the Krylov solvers' dot products, the
preconditioner's r·z) is formed in fixed blocks or tiles whose partial sums are added in
order, so a run on one thread and on two is the same to the last bit: explicit and
implicit steps, the stencil, CSR-tile and plain-loop kernels, GMRES, shapes and 3-D."""

import numba
import numpy as np
import pytest

import sssph

pytestmark = pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2,
                                reason="needs two numba threads")

CN = ["boundary.left={type='dirichlet',temperature=100.0}", "time.integrator=crank-nicolson", "time.dt=1.0", "time.end=10",
      "time.output_interval=5", "output.formats=[]"]


@pytest.mark.parametrize("keys", [
    ["domain.resolution=40"] + CN,                                         # stencil, CG
    ["domain.resolution=40", "time.end=10", "time.output_interval=5",
     "boundary.left={type='dirichlet',temperature=100.0}", "output.formats=[]",
     "time.integrator=predictor-corrector"],                                 # explicit
    ["domain.resolution=24", "sph.operator=tiled"] + CN,                      # CSR tiles
    ['domain.shape="disk"', "domain.radius=0.05", "domain.resolution=24",
     'conductivity.kl_method="numerical"', "conductivity.kl_terms=3",
     'boundary.outer={type="dirichlet",temperature=100.0}'] + CN[1:],      # shape, far pairs
    ["domain.size=[0.1, 0.1, 0.08]", "domain.resolution=10", "conductivity.kl_terms=4",
     "conductivity.correlation_length=[0.1, 0.1, 0.1]"] + CN,              # 3-D
    ["domain.resolution=20", "conductivity.kl_terms=1",
     "boundary.right={type='convection',heat_transfer_coefficient={mean=50.0,std=10.0,"
     "distribution='lognormal'},ambient_temperature=20.0}"] + CN,          # GMRES, extras
], ids=["stencil-cg", "explicit", "tiles", "disk", "box", "convection-gmres"])
def test_one_and_two_threads_give_the_same_bits(keys, monkeypatch):
    runs = []
    for threads in (1, 2):
        monkeypatch.setenv("SSSPH_THREADS", str(threads))     # the team, whatever the load
        ds = sssph.run({"name": "threads"}, keys + ["conductivity.std=5.0"],
                       progress=False).dataset
        assert ds.attrs["threads"] == threads
        runs.append(ds["coefficients"].values)
    assert np.array_equal(runs[0], runs[1]), np.abs(runs[0] - runs[1]).max()


def test_the_specialised_lattice_kernel_too(monkeypatch):
    monkeypatch.setenv("SSSPH_SPECIALIZE", "on")
    test_one_and_two_threads_give_the_same_bits(["domain.resolution=30"] + CN, monkeypatch)


def test_the_team_is_the_free_cores_or_the_setting(monkeypatch):
    """SSSPH_THREADS sets the team (at most numba's count); with every core kept busy by
    other processes the policy takes one thread."""
    import os
    import subprocess
    import sys

    from sssph.driver.threads import choose_threads

    monkeypatch.setenv("SSSPH_THREADS", "1")
    assert choose_threads().threads == 1
    monkeypatch.setenv("SSSPH_THREADS", "64")
    assert choose_threads().threads == numba.get_num_threads()
    monkeypatch.delenv("SSSPH_THREADS")
    spin = [subprocess.Popen([sys.executable, "-c", "while True: pass"])
            for _ in range(os.cpu_count() or 1)]
    try:
        import time

        time.sleep(0.5)
        choice = choose_threads()
    finally:
        for p in spin:
            p.kill()
            p.wait()
    assert choice.threads == 1 and "busy" in choice.reason, choice
