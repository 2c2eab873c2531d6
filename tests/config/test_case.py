"""Case files: defaults, overrides, validation messages, TOML round trip."""

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sssph.config import apply_overrides, builtin_cases, load_case, parse_override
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
    assert c.conductivity.std == 5.0 and c.conductivity.kl_terms == 5 and c.chaos.order == 2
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
@given(res=st.integers(min_value=2, max_value=20000),
       ratio=st.floats(0.5, 4.0, exclude_min=True))
def test_valid_resolutions_accepted_or_refused_cleanly(res, ratio):
    try:
        c = load_case("paper-dirichlet", [f"domain.resolution={res}",
                                          f"domain.smoothing_ratio={ratio!r}"])
    except CaseError as err:
        assert "domain.resolution" in str(err)
    else:
        assert c.domain.resolution == res


# ------------------------------------------------------------------ physical checks
@pytest.mark.parametrize("overrides,key,needle", [
    (["conductivity.kl_terms=0"], "conductivity.kl_terms", "when conductivity.std > 0"),
    (["conductivity.kl_method=numerical", "conductivity.kl_terms=200", "domain.resolution=12"],
     "conductivity.kl_terms", "144 particles"),
    (["conductivity.kl_method=numerical", "conductivity.kl_terms=40",
      "conductivity.kl_quadrature=32"], "conductivity.kl_terms", "32 quadrature points"),
    (["conductivity.kl_energy=1.0"], "conductivity.kl_energy", "infinitely many"),
    (["conductivity.std=1e-200"], "conductivity.std", "1e-200"),
    (["conductivity.correlation_length=[1e-12, 0.1]"], "conductivity.correlation_length",
     "1e-12"),
    (["method.name=collocation", "conductivity.std=0"], "conductivity.std", "needs a random"),
    (["time.end=1e9", "time.output_interval=1e-3"], "time.output_interval", "at most"),
    (["time.dt=1e-12"], "time.dt", "steps"),
    (["time.end=1e12", "time.output_interval=1e12"], "time.integrator", "crank-nicolson"),
    (["material.density=1e200", "material.specific_heat=1e200"], "material.density",
     "inf"),
    (["material.conductivity=1e-300", "material.density=1e300", "conductivity.std=0"],
     "material.conductivity",
     "diffusion rate"),
    (["domain.size=[1e-320, 0.1]"], "domain.size", "particle rows"),
    (["domain.size=[0.1, 1000]"], "domain.size", "particle rows"),
    (["initial.temperature=1e300"], "initial.temperature", "<= 1e+12"),
    (["boundary.left.temperature=1e20"], "boundary.left.temperature", "1e+20"),
    (["name=\"..\""], "name", "'..'"),
    (['name="a\\nb"'], "name", "'a\\nb'"),
    (["method.cache_dir=\"a\\u0000b\""], "method.cache_dir", "\\x00"),
    (["method.batch_size=1e12"], "method.batch_size", "<= 100000000"),
    (["sph.artificial_diffusion=1", "sph.signal_velocity=1e20"], "sph.signal_velocity",
     "1e6 times material.conductivity"),
    (["sph.artificial_diffusion=1e9"], "sph.artificial_diffusion", "1e+09"),
    (["domain.resolution=3"], "domain.resolution", "(3) is too coarse"),
    (["domain.smoothing_ratio=0.5"], "domain.smoothing_ratio", "reaches no neighbour"),
    (["domain.smoothing_ratio=0.6", "sph.laplacian_correction=false"],
     "domain.smoothing_ratio", "conducts 0.35 times the right rate"),
    (["time.startup_steps=1"], "time.startup_steps", "use 0 or 2"),
    (["time.startup_steps=5"], "time.startup_steps", "must be even"),
    (["domain.smoothing_ratio=0.4"], "domain.smoothing_ratio",
     "must be > 0.5, got 0.4: the kernel support 2h = 0.8 dx reaches no neighbour"),
    (["conductivity.nu=2"], "conductivity.nu", "must be 1.5 or 2.5, got 2"),
    (["initial.temperature=-274"], "initial.temperature", "must be >= -273.15, got -274"),
])
def test_physical_and_cross_checks(overrides, key, needle):
    with pytest.raises(CaseError) as info:
        load_case("paper-dirichlet", overrides)
    msg = str(info.value)
    assert info.value.key == key and needle in msg and "\n" not in msg, msg


def test_deterministic_case_may_have_no_kl_terms():
    c = load_case("paper-dirichlet", ["conductivity.std=0", "conductivity.kl_terms=0"])
    assert c.conductivity.kl_terms == 0 and not c.stochastic
    assert load_case(c.to_dict()) == c


def test_exclusive_keys_are_refused_together():
    with pytest.raises(CaseError) as info:
        load_case({"conductivity": {"std": 5.0, "kl_terms": 3, "kl_energy": 0.9}})
    assert info.value.key == "conductivity.kl_energy" and "not both" in str(info.value)
    c = load_case("paper-dirichlet", ["conductivity.kl_energy=0.9"])
    assert c.conductivity.kl_terms is None and c.conductivity.kl_energy == 0.9


def test_none_is_unset_only_where_the_default_is_unset():
    """As Case.to_dict leaves None out: a None value of a dict is the key's unset default."""
    c = load_case({"method": {"batch_size": None, "scheduler": None}, "time": {"dt": None},
                   "boundary": {"left": {"type": "neumann", "heat_flux": None}}})
    assert c.method.batch_size is None and c.time.dt is None
    assert c.boundary.left.heat_flux == 0.0
    for table, key in [("conductivity", "kl_terms"), ("domain", "resolution")]:
        with pytest.raises(CaseError, match="expected an integer, got None"):
            load_case({table: {key: None}})
    with pytest.raises(CaseError, match="needs a temperature"):
        load_case({"boundary": {"left": {"type": "dirichlet", "temperature": None}}})


@pytest.mark.parametrize("value,shown", [
    (10**400, "an integer of about 401 digits"),
    (float("nan"), "got nan"),
    ({"value": 1, "unit": "m"}, "{'value': 1, 'unit': 'm'}"),
    ([1.0] * 100, "..."),
    ("x" * 200, "..."),
])
def test_messages_show_the_bad_value_on_one_short_line(value, shown):
    # material.conductivity takes a number only (density takes an uncertain table too)
    with pytest.raises(CaseError) as info:
        load_case({"material": {"conductivity": value}})
    msg = str(info.value)
    assert shown in msg and "\n" not in msg and len(msg) < 200, msg


@pytest.mark.parametrize("text,key,needle", [
    ("domain.size=[0.1, 0.1", "domain.size", "not valid TOML"),
    ('name="x', "name", "not valid TOML"),
    ("domain.resolution=12\nchaos.order = 9", "domain.resolution", "single TOML value"),
    ("a\nb=1", '"a\\nb"', "printable"),
    ("domain.resolution=" + "9" * 5000, "domain.resolution", "integer"),
])
def test_bad_override_values(text, key, needle):
    with pytest.raises(CaseError) as info:
        load_case("paper-dirichlet", [text])
    assert info.value.key == key and needle in str(info.value), str(info.value)
    assert "\n" not in str(info.value)


def test_override_keys_may_have_spaces_around_dots():
    assert load_case("paper-dirichlet", [" domain . resolution = 30"]).domain.resolution == 30


@pytest.mark.parametrize("content,needle", [
    (b"\xff\xfe[domain]", "UTF-8"),
    (b"[domain]\nresolution = " + b"9" * 5000 + b"\n", "not valid TOML"),
    (b"[domain]\nresolution = 12\n[domain]\n", "not valid TOML"),
])
def test_unreadable_case_files(tmp_path, content, needle):
    f = tmp_path / "c.toml"
    f.write_bytes(content)
    with pytest.raises(CaseError, match=needle) as info:
        load_case(f)
    assert info.value.key == "CASE" and "\n" not in str(info.value)


def test_missing_and_odd_case_paths(tmp_path):
    for case, needle in ((tmp_path, "a directory"), (tmp_path / "x" / "c.toml", "no such file"),
                         ("x" * 5000 + ".toml", "no such file"), ("a\0b.toml", "no such file"),
                         ("sub/dir", "no such file")):
        with pytest.raises(CaseError, match=needle) as info:
            load_case(case)
        assert info.value.key == "CASE" and "\n" not in str(info.value)


# ------------------------------------------------------------------ memory refusal
def test_check_memory_passes_a_run_that_fits():
    from sssph.driver.memory import check_memory, estimate_memory

    case = load_case("paper-dirichlet")
    est = check_memory(case, available=64 * 2**30)
    assert est == estimate_memory(case)


def test_check_memory_refuses_naming_the_key_estimate_and_what_fits():
    from sssph.driver.memory import check_memory, estimate_memory, format_bytes

    case = load_case("paper-dirichlet", ["domain.resolution=4000"])
    need = estimate_memory(case).total
    with pytest.raises(CaseError) as info:
        check_memory(case, available=int(need / 2))
    msg = str(info.value)
    assert info.value.key == "domain.resolution" and "\n" not in msg
    assert format_bytes(need) in msg and format_bytes(need / 2) + " available" in msg
    fit = int(msg.split("at most ")[1].split()[0])
    assert 2000 <= fit < 4000
    fits = load_case("paper-dirichlet", [f"domain.resolution={fit}"])
    assert check_memory(fits, available=int(need / 2)).total <= 0.9 * need / 2
    # 90 % margin: just above it is refused
    with pytest.raises(CaseError):
        check_memory(case, available=int(need / 0.9) - 2**20)
    check_memory(case, available=int(need / 0.9) + 2**20)


@pytest.mark.parametrize("overrides,keys", [
    (["conductivity.kl_terms=60", "chaos.order=6", "domain.resolution=20"],
     {"chaos.order", "conductivity.kl_terms"}),
    (["chaos.order=12", "conductivity.kl_terms=4", "conductivity.kl_cluster_tolerance=0",
      "domain.resolution=100"], {"chaos.order"}),
    (["method.name=collocation", "method.level=12", "conductivity.kl_terms=12",
      "domain.resolution=20"], {"method.level", "conductivity.kl_terms"}),
    (["method.name=monte-carlo", "method.samples=100000000", "method.workers=1",
      "conductivity.kl_terms=100", "domain.resolution=20"],
     {"method.samples", "conductivity.kl_terms"}),
    (["conductivity.kl_method=numerical", "conductivity.kl_quadrature=20000",
      "domain.resolution=200", "chaos.order=1"],
     {"domain.resolution", "conductivity.kl_quadrature"}),
    (["time.end=60", "time.output_interval=0.001", "domain.resolution=60"],
     {"time.output_interval", "domain.resolution"}),
])
def test_check_memory_names_the_key_that_needs_the_smallest_change(overrides, keys):
    from sssph.driver.memory import check_memory

    case = load_case("paper-dirichlet", overrides)
    with pytest.raises(CaseError) as info:
        check_memory(case, available=2**30)
    msg = str(info.value)
    assert info.value.key in keys and "needs an estimated" in msg and "fits" in msg, msg
    # the other candidate is offered too
    assert all(k in msg for k in keys), msg


def test_memory_estimate_is_arithmetic_for_any_size():
    import time

    from sssph.driver.memory import estimate_memory, format_bytes

    t0 = time.perf_counter()
    huge = [load_case("paper-dirichlet", ["domain.resolution=20000", "chaos.order=12",
                                          "conductivity.kl_terms=499"]),
            load_case("paper-dirichlet", ["method.name=collocation", "method.level=12",
                                          "conductivity.kl_terms=499"]),
            load_case("paper-dirichlet", ["method.name=collocation", "method.grid=smolyak",
                                          "method.level=12", "conductivity.kl_terms=499"])]
    totals = [estimate_memory(c).total for c in huge]
    assert time.perf_counter() - t0 < 1.0
    assert all(t > 2**50 for t in totals)
    assert format_bytes(totals[1]).endswith(" bytes") and format_bytes(2**41) == "2.00 TiB"


def test_memory_check_can_be_turned_off(monkeypatch):
    from sssph.driver.memory import check_memory

    case = load_case("paper-dirichlet", ["domain.resolution=20000"])
    monkeypatch.setenv("SSSPH_MEMORY_CHECK", "off")
    assert check_memory(case, available=2**30).total > 2**40
    monkeypatch.setenv("SSSPH_MEMORY_CHECK", "on")
    with pytest.raises(CaseError):
        check_memory(case, available=2**30)


def test_available_memory_is_positive_or_unknown():
    from sssph.driver.memory import available_memory

    avail = available_memory()
    assert avail is None or avail > 0


def test_run_is_refused_before_building_anything(monkeypatch):
    import sssph
    import sssph.driver.galerkin
    import sssph.driver.memory

    def boom(*args, **kwargs):
        raise AssertionError("build_problem must not be reached")

    monkeypatch.setattr(sssph.driver.galerkin, "build_problem", boom)
    monkeypatch.setattr(sssph.driver.memory, "available_memory", lambda: 2**30)
    with pytest.raises(CaseError, match="domain.resolution"):
        sssph.run("paper-dirichlet", ["domain.resolution=2000"], progress=False)


def test_memory_refusal_offers_only_admissible_kl_terms():
    """The largest kl_terms that fits is lowered to one that splits no tied pair of the
    analytic spectrum (paper square: 1, 3, 5, 6, 8, ...)."""
    from sssph.driver.memory import admissible_kl_terms

    case = load_case("paper-dirichlet", ["conductivity.kl_terms=12"])
    assert [admissible_kl_terms(case, "conductivity.kl_terms", f) for f in range(1, 10)] == \
        [1, 1, 3, 3, 5, 6, 6, 8, 8]
    free = load_case("paper-dirichlet", ["conductivity.kl_terms=12",
                                         "conductivity.kl_cluster_tolerance=0"])
    assert [admissible_kl_terms(free, "conductivity.kl_terms", f) for f in (2, 4, 7)] == [2, 4, 7]


@pytest.mark.parametrize("size,res", [([0.06, 0.005], 60), ([0.1, 0.1], 3),
                                      ([0.1, 0.1, 0.02], 10), ([0.1, 0.1, 0.02], 27)])
def test_too_coarse_names_the_smallest_resolution_that_fits(size, res):
    """Issue 32, item 6: the fin at 60 needs 63; the number given is accepted and the one
    below it is refused (in 3-D the rows along z round, so it is found by trying)."""
    keys = [f"domain.size={size}", "conductivity.correlation_length=0.1"]
    with pytest.raises(CaseError) as info:
        load_case("paper-dirichlet", keys + [f"domain.resolution={res}"])
    least = int(str(info.value).rsplit("at least ", 1)[1])
    assert least > res
    if size == [0.06, 0.005]:
        assert least == 63
    load_case("paper-dirichlet", keys + [f"domain.resolution={least}"])
    if least - 1 > res:
        with pytest.raises(CaseError, match="too coarse"):
            load_case("paper-dirichlet", keys + [f"domain.resolution={least - 1}"])


def test_an_unknown_edge_of_a_rectangle_suggests_only_its_own_edges():
    with pytest.raises(CaseError) as info:
        load_case("paper-dirichlet", ['boundary.fron={type="neumann"}'])
    assert "front" not in str(info.value) and "left, right, bottom, top" in str(info.value)
    with pytest.raises(CaseError, match=r"did you mean 'boundary.left'"):
        load_case("paper-dirichlet", ['boundary.lfet={type="neumann"}'])
