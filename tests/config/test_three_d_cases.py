"""3-D case files (issue 17) through the command line: boxes and extrusions run, with
3-D positions in results.nc and VTK; every key of the wrong dimension is one line naming
the key, with exit status 2 and nothing written; 2-D cases are unchanged."""

import glob

import meshio
import numpy as np
import pytest
import xarray as xr

from case_files import run_case
from sssph.config import load_case



BOX = "size = [0.1, 0.1, 0.05]\nresolution = 12"
BAD = [
    ("size = [0.1, 0.1]", '[boundary.back]\ntype = "dirichlet"\ntemperature = 1.0', "",
     "", "boundary.back", "only a 3-D domain"),
    ("size = [0.1, 0.1]", "", "std = 1.0\ncorrelation_length = [0.1, 0.1, 0.1]", "",
     "conductivity.correlation_length", "[bx, by] on a 2-D domain"),
    (BOX, "", "std = 1.0\ncorrelation_length = [0.1, 0.1]", "",
     "conductivity.correlation_length", "[bx, by, bz] on a 3-D domain"),
    ("size = [0.1, 0.1, 0.05]\nthickness = 0.02", "", "std = 0.0", "", "domain.thickness",
     "three-number domain.size"),
    ("size = [0.1, 0.1, 0.05, 0.1]", "", "std = 0.0", "", "domain.size",
     "two numbers [x, y] or three numbers [x, y, z]"),
    ("size = [0.1, 0.1, 0.004]\nresolution = 20", "", "std = 0.0", "", "domain.resolution",
     "layer(s) along z"),
    (BOX + "\njitter = 0.2", "", "std = 0.0", "", "domain.jitter", "3-D"),
    ('shape = "disk"\nradius = 0.05\nthickness = 0.04\nresolution = 20',
     '[boundary.bakc]\ntype = "dirichlet"\ntemperature = 1.0', "std = 0.0", "",
     "boundary.bakc", "outer, back, front"),
    (BOX, "", "std = 0.0", "[output]\nprobes = [[0.0, 0.0]]", "output.probes",
     "needs 3 coordinates"),
    ("size = [0.1, 0.1]", "", "std = 0.0", "[output]\nprobes = [[0.0, 0.0, 0.0]]",
     "output.probes", "needs 2 coordinates"),
    (BOX, "", "std = 0.0", "[output]\nprobes = [[0.0, 0.0, 0.03]]", "output.probes",
     "outside the domain's depth"),
]


@pytest.mark.parametrize("domain,boundary,conductivity,extra,key,needle", BAD)
def test_a_key_of_the_wrong_dimension_is_one_line_naming_it(capsys, tmp_path, domain,
                                                            boundary, conductivity, extra,
                                                            key, needle):
    rc, lines, out = run_case(capsys, tmp_path, domain, boundary, conductivity, extra)
    assert rc == 2 and len(lines) == 1, lines
    assert lines[0].startswith("sssph: error:") and f"'{key}'" in lines[0], lines
    assert needle in lines[0], lines
    assert not out.exists()


def test_a_box_runs_with_3d_positions_in_results_and_vtk(capsys, tmp_path):
    rc, lines, out = run_case(capsys, tmp_path, BOX, boundary=(
        '[boundary.back]\ntype = "dirichlet"\ntemperature = 80.0\n'
        '[boundary.top]\ntype = "convection"\nheat_transfer_coefficient = 50.0\n'
        'ambient_temperature = 20.0'), extra="[output]\nprobes = [[0.0, 0.0, 0.01]]")
    assert rc == 0, lines
    ds = xr.open_dataset(out / "results.nc")
    assert ds["position"].shape == (12 * 12 * 6, 3) and list(ds["dim"].values) == ["x", "y", "z"]
    assert list(ds["boundary"].values) == ["left", "right", "bottom", "top", "back", "front"]
    pos = ds["position"].values
    # the closest face of each particle, and its distance
    back = ds["wall_piece"].values == 4
    np.testing.assert_allclose(ds["wall_distance"].values[back], 0.025 + pos[back, 2])
    assert ds["probe_position"].shape == (1, 3)
    mesh = meshio.read(sorted(glob.glob(str(out / "vtk" / "*.vtu")))[-1])
    assert mesh.points.shape == pos.shape
    np.testing.assert_array_equal(np.sort(mesh.points[:, 2]), np.sort(pos[:, 2]))
    np.testing.assert_allclose(mesh.point_data["mean"], ds["mean"].values[-1])
    figures = sorted(p.name for p in (out / "figures").iterdir())
    assert "std_slices.png" in figures and "frames.png" in figures
    ds.close()


def test_an_extruded_shape_names_its_faces_and_fills_its_volume(capsys, tmp_path):
    rc, lines, out = run_case(capsys, tmp_path,
                          'shape = "annulus"\nradius = 0.05\ninner_radius = 0.02\n'
                          'thickness = 0.03\nresolution = 20',
                          boundary='[boundary.inner]\ntype = "dirichlet"\ntemperature = 90.0')
    assert rc == 0, lines
    ds = xr.open_dataset(out / "results.nc")
    assert list(ds["boundary"].values) == ["inner", "outer", "back", "front"]
    pos = ds["position"].values
    r = np.hypot(pos[:, 0], pos[:, 1])
    assert np.all((r > 0.02) & (r < 0.05)) and np.all(np.abs(pos[:, 2]) < 0.015)
    assert len(np.unique(np.round(pos[:, 2], 9))) == 6       # round(0.03 / 0.005) layers
    ds.close()


def test_scalar_and_default_correlation_lengths_follow_the_dimension():
    box = load_case({"domain": {"size": [0.1, 0.1, 0.05]},
                     "conductivity": {"std": 1.0, "kl_terms": 4}})
    assert box.domain.dim == 3 and box.conductivity.correlation_length == (0.1, 0.1, 0.1)
    one = load_case({"domain": {"size": [0.1, 0.1, 0.05]},
                     "conductivity": {"std": 1.0, "correlation_length": 0.03, "kl_terms": 4}})
    assert one.conductivity.correlation_length == (0.03, 0.03, 0.03)
    flat = load_case({"conductivity": {"std": 1.0, "correlation_length": 0.03, "kl_terms": 4}})
    assert flat.domain.dim == 2 and flat.conductivity.correlation_length == (0.03, 0.03)
    # the resolved case reads back unchanged, and a 2-D one writes no back/front faces
    assert load_case(box.to_dict()) == box
    assert "back" not in flat.to_dict()["boundary"]
    assert load_case(flat.to_dict()) == flat


def test_the_heated_block_is_a_built_in_3d_case():
    case = load_case("heated-block")
    assert case.domain.dim == 3 and case.boundary_labels()[-2:] == ("back", "front")
    assert case.random_input_keys()[:4] == tuple(
        f"boundary.left.{k}" for k in ("temperature", "heat_flux", "ambient_temperature",
                                       "heat_transfer_coefficient"))
    assert "boundary.front.temperature" in case.random_input_keys()


def test_back_and_front_names_are_faces_only_where_there_are_faces():
    """A 2-D polygon may name an edge group 'back'; an extrusion may not (its face z =
    −Lz/2 has that name), nor may a box's face table take edges."""
    from sssph.errors import CaseError

    square = [[0, 0], [0.1, 0], [0.1, 0.1], [0, 0.1]]
    hot = {"type": "dirichlet", "temperature": 80.0, "edges": [0, 1]}
    flat = load_case({"domain": {"shape": "polygon", "vertices": square},
                      "boundary": {"back": hot}})
    assert flat.boundary.pieces("back") == ("edge0", "edge1")
    with pytest.raises(CaseError) as err:
        load_case({"domain": {"shape": "polygon", "vertices": square, "thickness": 0.02,
                              "resolution": 20}, "boundary": {"back": hot}})
    assert err.value.key == "boundary.back" and "face" in str(err.value)
    with pytest.raises(CaseError) as err:
        load_case({"domain": {"size": [0.1, 0.1, 0.05]},
                   "boundary": {"back": {"type": "dirichlet", "temperature": 1.0,
                                         "edges": [0]}}})
    assert err.value.key == "boundary.back.edges"


def test_3d_messages_give_three_coordinates():
    """The warning of a Gaussian field that is often negative names the particle's x, y
    and z; an extruded rectangle's admissible analytic truncations use its three sides."""
    import warnings

    from sssph.driver.memory import admissible_kl_terms
    from sssph.driver.checks import warn_negative_conductivity
    from sssph.driver.problem import build_problem
    from sssph.errors import SssphWarning

    prob = build_problem(load_case("heated-block", ["domain.resolution=12",
                                                    "conductivity.std=20", "chaos.order=1"]))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert warn_negative_conductivity(prob) > 1e-6
    msg = [str(w.message) for w in caught if issubclass(w.category, SssphWarning)]
    assert msg and "z = " in msg[0], msg
    case = load_case({"domain": {"size": [0.1, 0.1], "thickness": 0.1, "resolution": 12},
                      "conductivity": {"std": 1.0, "kl_terms": 4}})
    assert case.domain.box == (0.1, 0.1, 0.1)
    assert admissible_kl_terms(case, "conductivity.kl_terms", 6) == 4     # cube: 1, 4, 7


def test_a_mesh_extruded_runs_with_its_names_and_the_faces(capsys, tmp_path):
    from pathlib import Path

    mesh = Path(__file__).parents[1] / "data" / "plate_hole.msh"
    rc, lines, out = run_case(capsys, tmp_path, f'shape = "mesh"\nfile = "{mesh}"\n'
                          'thickness = 0.03\nresolution = 40',
                          boundary='[boundary.front]\ntype = "dirichlet"\ntemperature = 60.0')
    assert rc == 0, lines
    ds = xr.open_dataset(out / "results.nc")
    names = list(ds["boundary"].values)
    assert names[-2:] == ["back", "front"] and len(names) > 2
    assert ds["position"].shape[1] == 3
    ds.close()
