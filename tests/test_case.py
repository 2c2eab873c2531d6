"""Case files: defaults, overrides, validation messages, TOML round trip."""

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sssph.case import apply_overrides, builtin_cases, load_case, parse_override
from sssph.errors import CaseError


def test_builtin_cases_exist_with_descriptions():
    cases = builtin_cases()
    assert {"paper-dirichlet", "paper-neumann"} <= set(cases)
    assert all(desc for desc in cases.values())


def test_paper_parameters_follow_errata():
    c = load_case("paper-dirichlet")
    assert c.domain.size == (0.1, 0.1)
    assert (c.material.conductivity, c.material.density, c.material.specific_heat) == \
        (50.0, 7850.0, 490.0)
    assert c.conductivity.std == 5.0 and c.conductivity.kl_terms == 4 and c.chaos.order == 2
    assert c.conductivity.correlation_length == (0.1, 0.1)
    assert c.boundary.left.temperature == 100.0 and c.boundary.top.temperature == 20.0
    assert (c.time.end, c.time.output_interval) == (60.0, 15.0)
    n = load_case("paper-neumann")
    assert n.boundary.left.type == "neumann" and n.boundary.left.heat_flux == 1.0e5
    # 10 W through a 0.1 m edge of a 1 mm plate
    assert n.boundary.left.heat_flux * 0.1 * 1e-3 == pytest.approx(10.0)


@pytest.mark.parametrize("text,path,value", [
    ("domain.resolution=50", ["domain", "resolution"], 50),
    ("domain.size=[0.1,0.06]", ["domain", "size"], [0.1, 0.06]),
    ("boundary.left.temperature=100.0", ["boundary", "left", "temperature"], 100.0),
    ("time.integrator=crank-nicolson", ["time", "integrator"], "crank-nicolson"),
    ('boundary.top={type="neumann", heat_flux=0.0}', ["boundary", "top"],
     {"type": "neumann", "heat_flux": 0.0}),
    ("output.formats=netcdf", ["output", "formats"], "netcdf"),
])
def test_parse_override(text, path, value):
    assert parse_override(text) == (path, value)


def test_overrides_apply_in_order_later_wins():
    c = load_case("paper-dirichlet", ["domain.resolution=30", "domain.resolution=40",
                                      "domain.size=[0.1,0.06]"])
    assert c.domain.resolution == 40 and c.domain.size == (0.1, 0.06)


def test_string_value_is_validated():
    with pytest.raises(CaseError, match=r"'time.integrator'.*allowed: .*crank-nicolson"):
        load_case("paper-dirichlet", ["time.integrator=crank-nicolsen"])
    assert load_case("paper-dirichlet", ["time.integrator=crank-nicolson"]).time.integrator \
        == "crank-nicolson"


@pytest.mark.parametrize("override,key", [
    ("domain.resolution=0", "domain.resolution"),
    ("domain.resolution=abc", "domain.resolution"),
    ("domain.size=[0.1]", "domain.size"),
    ("domain.size=[-0.1, 0.1]", "domain.size"),
    ("material.density=-1", "material.density"),
    ("conductivity.std=60", "conductivity.std"),
    ("conductivity.covariance=gauss", "conductivity.covariance"),
    ("conductivity.kl_method=fem", "conductivity.kl_method"),
    ("chaos.order=-1", "chaos.order"),
    ("time.output_interval=7", "time.output_interval"),
    ("time.dt=100", "time.dt"),
    ("boundary.left.type=robin", "boundary.left.type"),
    ("boundary.left.heat_flux=3", "boundary.left.heat_flux"),
    ("output.formats=[\"pdf\"]", "output.formats"),
    ("domain.resolutoin=5", "domain.resolutoin"),
    ("bogus.key=1", "bogus"),
    ("sph.laplacian_correction=1", "sph.laplacian_correction"),
])
def test_bad_values_name_their_key(override, key):
    with pytest.raises(CaseError) as info:
        load_case("paper-dirichlet", [override])
    msg = str(info.value)
    assert f"'{key}'" in msg and "\n" not in msg


def test_unknown_key_suggests_the_right_one():
    with pytest.raises(CaseError, match="did you mean 'domain.resolution'"):
        load_case("paper-dirichlet", ["domain.resolutoin=5"])


def test_unknown_case_lists_builtins():
    with pytest.raises(CaseError, match="paper-dirichlet"):
        load_case("paper-dirichlett")
    with pytest.raises(CaseError, match="no case file"):
        load_case("missing.toml")


def test_toml_roundtrip(tmp_path):
    c = load_case("paper-neumann", ["domain.resolution=33", "output.threshold=45.0"])
    f = tmp_path / "c.toml"
    f.write_text(c.to_toml())
    assert load_case(f) == c
    assert load_case(c.to_dict()) == c


def test_override_through_a_value_is_an_error():
    with pytest.raises(CaseError, match="domain.resolution"):
        apply_overrides({"domain": {"resolution": 5}}, ["domain.resolution.x=1"])


@settings(max_examples=40, deadline=None)
@given(res=st.integers(min_value=2, max_value=20000), ratio=st.floats(0.5, 4.0))
def test_valid_resolutions_accepted_or_refused_cleanly(res, ratio):
    try:
        c = load_case("paper-dirichlet", [f"domain.resolution={res}",
                                          f"domain.smoothing_ratio={ratio!r}"])
    except CaseError as err:
        assert "domain.resolution" in str(err)
    else:
        assert c.domain.resolution == res
