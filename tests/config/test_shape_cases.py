"""Shape case files through the command line (issue 14): every bad geometry is one line
naming the key, with exit status 2 and nothing written; a gmsh mesh with physical names
(``tests/data/plate_hole.msh``, made from ``plate_hole.geo`` with the gmsh package) runs
with its boundary names."""

from pathlib import Path

import meshio
import numpy as np
import pytest
import xarray as xr

from case_files import BASE, run_case
from sssph.cli import main

DATA = Path(__file__).parents[1] / "data"



SQUARE = "[[0, 0], [0.1, 0], [0.1, 0.1], [0, 0.1]]"
BAD = [
    ('shape = "polygon"\nvertices = [[0, 0], [0.1, 0.1], [0.1, 0], [0, 0.1]]',
     "", "domain.vertices", "intersects itself"),
    ('shape = "polygon"\nvertices = [[0, 0], [0.1, 0], [0.2, 0]]', "", "domain.vertices",
     "vertices"),
    ('shape = "polygon"\nvertices = [[0, 0], [0.1, 0], [0.1, 0.1], [0.1, 0.1]]', "",
     "domain.vertices", "coincide"),
    (f'shape = "polygon"\nvertices = {SQUARE}\nholes = [{{center = [0.2, 0.05], radius = 0.01}}]',
     "", "domain.holes[0]", "not strictly inside"),
    (f'shape = "polygon"\nvertices = {SQUARE}\nholes = [{{center = [0.05, 0.05], radius = 0.02}}, '
     '{center = [0.06, 0.05], radius = 0.02}]', "", "domain.holes[1]", "overlaps"),
    (f'shape = "polygon"\nvertices = {SQUARE}\nholes = [{{radius = 0.02}}]', "",
     "domain.holes[0]", "center"),
    ('shape = "disk"\nradius = -0.05', "", "domain.radius", "> 0"),
    ('shape = "annulus"\nradius = 0.05\ninner_radius = 0.05', "", "domain.inner_radius",
     "smaller than domain.radius"),
    ('shape = "annulus"\nradius = 0.05', "", "domain.inner_radius", "missing"),
    ('shape = "disk"\nradius = 0.05\nsize = [0.1, 0.1]', "", "domain.size", "not allowed"),
    ('shape = "mesh"\nfile = "nowhere.msh"', "", "domain.file", "does not exist"),
    ('shape = "disk"\nradius = 0.05', '[boundary.outr]\ntype = "dirichlet"\ntemperature = 1.0',
     "boundary.outr", "the disk's boundaries are: outer"),
    ('shape = "disk"\nradius = 0.05',
     '[boundary.outer]\ntype = "dirichlet"\ntemperature = 1.0\nedges = [0]',
     "boundary.outer.edges", "only a polygon"),
    (f'shape = "polygon"\nvertices = {SQUARE}',
     '[boundary.hot]\ntype = "dirichlet"\ntemperature = 1.0\nedges = [4]',
     "boundary.hot.edges", "allowed 0 to 3"),
    (f'shape = "polygon"\nvertices = {SQUARE}',
     '[boundary.hot]\ntype = "dirichlet"\ntemperature = 1.0\nedges = [1]\n'
     '[boundary.edge1]\ntype = "neumann"\nheat_flux = 1.0',
     "boundary.edge1", "already given by [boundary.hot]"),
    # a hole smaller than a lattice cell: no ghost beyond its wall, which would be lost
    ('shape = "annulus"\nradius = 0.05\ninner_radius = 0.0008\nresolution = 40', "",
     "domain.resolution", "boundary 'inner'"),
    ('shape = "disk"\nradius = 0.05', "", "output.probes", "outside the domain"),
    # two blocks joined by a 2 mm bridge, at dx = 5 mm: no particle in the bridge
    ('shape = "polygon"\nvertices = [[0, 0], [0.04, 0], [0.04, 0.049], [0.06, 0.049], '
     '[0.06, 0], [0.1, 0], [0.1, 0.1], [0.06, 0.1], [0.06, 0.051], [0.04, 0.051], '
     '[0.04, 0.1], [0, 0.1]]\nresolution = 20', "", "domain.resolution", "near (0.0"),
]


EXTRA = {"output.probes": "[output]\nprobes = [[0.0, 0.0], [0.04, 0.04]]"}


@pytest.mark.parametrize("domain,boundary,key,needle", BAD)
def test_bad_geometry_is_one_line_naming_the_key(capsys, tmp_path, domain, boundary, key,
                                                 needle):
    rc, lines, out = run_case(capsys, tmp_path, domain, boundary, extra=EXTRA.get(key, ""))
    assert rc == 2 and len(lines) == 1, lines
    assert lines[0].startswith("sssph: error:") and f"'{key}'" in lines[0], lines
    assert needle in lines[0], lines
    assert not out.exists()


def test_the_analytic_kl_is_refused_off_the_rectangle(capsys, tmp_path):
    rc, lines, out = run_case(capsys, tmp_path, 'shape = "disk"\nradius = 0.05',
                          conductivity='std = 5.0\nkl_method = "analytic"')
    assert rc == 2 and len(lines) == 1 and "'conductivity.kl_method'" in lines[0], lines
    assert "numerical" in lines[0] and not out.exists()


def test_a_shape_needs_the_laplacian_correction(capsys, tmp_path):
    rc, lines, out = run_case(capsys, tmp_path, 'shape = "disk"\nradius = 0.05',
                          extra="[sph]\nlaplacian_correction = false")
    assert rc == 2 and len(lines) == 1 and "'sph.laplacian_correction'" in lines[0], lines


def test_a_table_applies_to_its_own_edges_only(capsys, tmp_path):
    """[boundary.edge0] with edges = [1] sets edge1; edge0 keeps no table (insulated)."""
    from sssph.config import load_case

    case = load_case({"domain": {"shape": "polygon", "vertices": [[0, 0], [0.1, 0],
                                                                  [0.1, 0.1], [0, 0.1]]},
                      "boundary": {"edge0": {"type": "dirichlet", "temperature": 50.0,
                                             "edges": [1]}}})
    walls = case.boundary.walls(case.domain.geometry().names)
    assert walls["edge1"].kind == "dirichlet" and walls["edge0"].kind == "neumann"
    assert walls["edge0"].heat_flux == 0.0
    again = load_case(case.to_dict())
    assert again.boundary == case.boundary and again.domain == case.domain


def _mesh_errors(tmp_path):
    pts = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float)
    solid = tmp_path / "solid.vtu"
    meshio.write(solid, meshio.Mesh(pts, [("tetra", np.array([[0, 1, 2, 3]]))]))
    flat = tmp_path / "flat.vtu"
    meshio.write(flat, meshio.Mesh(pts[:3], [("triangle", np.array([[0, 1, 2]]))]))
    return [(solid, "not a 2-D mesh"), (flat, "no named boundary")]


def test_a_mesh_that_is_not_2d_or_has_no_named_boundary_is_refused(capsys, tmp_path):
    for path, needle in _mesh_errors(tmp_path):
        rc, lines, out = run_case(capsys, tmp_path, f'shape = "mesh"\nfile = "{path}"')
        assert rc == 2 and len(lines) == 1 and "'domain.file'" in lines[0], lines
        assert needle in lines[0], lines


def test_a_gmsh_mesh_runs_with_its_physical_names(capsys, tmp_path):
    boundary = ('[boundary.hot]\ntype = "dirichlet"\ntemperature = 100.0\n'
                '[boundary.hole]\ntype = "neumann"\nheat_flux = -1000.0')
    rc, lines, out = run_case(capsys, tmp_path, f'shape = "mesh"\nfile = "{DATA / "plate_hole.msh"}"'
                          "\nresolution = 30", boundary)
    assert rc == 0, lines
    ds = xr.open_dataset(out / "results.nc")
    assert list(ds["boundary"].values) == ["bottom", "right", "top", "hot", "hole"]
    # the particles fill the plate around the hole (a 20-gon in the mesh)
    area = 0.1 * 0.06 - 0.5 * 20 * 0.012 ** 2 * np.sin(2 * np.pi / 20)
    assert float(ds["volume"].sum()) == pytest.approx(area, rel=1e-9)
    x = ds["position"].values
    assert np.all(np.hypot(x[:, 0] + 0.015, x[:, 1]) > 0.0115)
    d = ds["wall_distance"].values
    assert d.min() > 0 and d.max() < 0.03
    # the hot edge heats the plate, the hole cools it
    T = ds["mean"].values[-1]
    assert T.max() > 20.0 and T[np.argmin(np.abs(x[:, 0] + 0.05))] > T.mean()


def test_a_relative_mesh_path_is_taken_from_the_case_files_folder(capsys, tmp_path):
    (tmp_path / "m").mkdir()
    (tmp_path / "m" / "plate.msh").write_bytes((DATA / "plate_hole.msh").read_bytes())
    case = tmp_path / "m" / "case.toml"
    case.write_text(f'[domain]\nshape = "mesh"\nfile = "plate.msh"\nresolution = 20\n{BASE}')
    rc = main(["run", str(case), "--out", str(tmp_path / "out"), "--quiet"])
    assert rc == 0, capsys.readouterr().err
