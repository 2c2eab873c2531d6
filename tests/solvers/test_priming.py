"""Every kernel a time step calls is compiled (or loaded from numba's cache) in the
set-up before the first step: no numba dispatcher gains a compiled signature during
the steps. Checked in fresh processes, where nothing was compiled before, for each
scheme with the symmetric (PCG) and the non-symmetric (GMRES) conductivity forms."""

import json
import subprocess
import sys
import textwrap

import pytest

SCRIPT = textwrap.dedent("""
    import gc, json, sys
    import numpy as np
    from numba.core.dispatcher import Dispatcher
    from sssph.config import load_case
    from sssph.driver.problem import build_problem
    from sssph.solvers.timestepping import get_integrator

    name, form = sys.argv[1], sys.argv[2]
    case = load_case("paper-dirichlet", ["domain.resolution=10", "conductivity.kl_terms=3",
                                         f"sph.conductivity_mean={form!r}".replace("'", '"')])
    op = build_problem(case).operator
    T0 = np.zeros((op.n, op.P)); T0[:, 0] = 20.0

    def compiled():
        return {f"{d.py_func.__module__}.{d.py_func.__qualname__}": len(d.signatures)
                for d in gc.get_objects() if isinstance(d, Dispatcher)}

    seen = {}
    def prepare(setup):
        stepper = setup()
        seen["before"] = compiled()
        return stepper

    steps = []
    get_integrator(name).integrate(op, T0, np.array([0.0, 3.0, 6.0]), 0.5,
                                   startup_steps=4, prepare=prepare,
                                   progress=steps.append)
    after = compiled()
    grew = sorted(k for k, v in after.items() if v > seen["before"].get(k, 0))
    print(json.dumps({"steps": len(steps), "grew": grew,
                      "kernels": sum(v > 0 for v in seen["before"].values())}))
""")


@pytest.mark.parametrize("form", ["arithmetic", "neighbour"])
@pytest.mark.parametrize("name", ["predictor-corrector", "crank-nicolson", "backward-euler"])
def test_no_kernel_compiles_during_the_steps(tmp_path, name, form):
    script = tmp_path / "prime.py"
    script.write_text(SCRIPT)
    out = subprocess.run([sys.executable, str(script), name, form], capture_output=True,
                         text=True, timeout=300, check=True)
    got = json.loads(out.stdout.strip().splitlines()[-1])
    assert got["steps"] == 12
    assert got["kernels"] >= 1            # the set-up did compile (or load) something
    assert got["grew"] == [], f"compiled inside the steps: {got['grew']}"
