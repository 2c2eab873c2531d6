"""Property-based tests of the case loader: whatever document or ``--set`` string a user
writes, the loader either returns a valid Case or raises the project's own input error
(:class:`~sssph.errors.CaseError`) with a one-line message naming a key -- never a
TypeError, OverflowError, KeyError, ... from deeper down.

Documents are random mutations of the built-in cases (so the deep checks are reached,
not only the first key) mixed with wholly random nested tables, built from every value
type TOML can represent (integers of any size, floats incl. nan/inf, booleans, strings,
arrays, tables, dates and times).
"""

import copy
import dataclasses
import datetime as _dt
import tomllib
from importlib import resources

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sssph.config import Case, load_case
from sssph.config import schema
from sssph.errors import CaseError

SETTINGS = settings(max_examples=1000, derandomize=True, deadline=None, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

SECTIONS = {f.name: f.type for f in dataclasses.fields(Case)}
SECTION_KEYS = {
    "domain": schema.DomainSpec, "material": schema.MaterialSpec,
    "conductivity": schema.ConductivitySpec, "chaos": schema.ChaosSpec,
    "initial": schema.InitialSpec, "time": schema.TimeSpec, "sph": schema.SphSpec,
    "output": schema.OutputSpec, "method": schema.MethodSpec,
}
KEYS = {s: [f.name for f in dataclasses.fields(cls)] for s, cls in SECTION_KEYS.items()}
KEYS["boundary"] = list(schema.SIDES)
SIDE_KEYS = [f.name for f in dataclasses.fields(schema.BoundarySpec)]
WORDS = sorted({*schema.OUTPUT_FORMATS, *schema.registry("kl_method"),
                *schema.CONDUCTIVITY_MEANS, *schema.METHODS, *schema.SAMPLINGS, *schema.GRIDS,
                *schema.DISTRIBUTIONS, "dirichlet", "neumann", "exponential",
                "squared_exponential", "matern", "cubic_spline", "wendland_c2",
                "predictor-corrector", "crank-nicolson", "backward-euler", "compiled",
                "scipy", "off", "tcp://127.0.0.1:8786", ""})


def _builtin(name):
    text = resources.files("sssph.config.cases").joinpath(f"{name}.toml").read_text("utf-8")
    return tomllib.loads(text)


BASES = [_builtin("paper-dirichlet"), _builtin("paper-neumann"), {}]

# ------------------------------------------------------------------ value strategies
names = st.one_of(st.sampled_from(sorted({*SECTIONS, *(k for v in KEYS.values() for k in v),
                                          *SIDE_KEYS})),
                  st.text(max_size=8))
small_numbers = st.one_of(
    st.integers(-3, 40),
    st.sampled_from([0, 1, 2, 4, 12, 16, 100, 500, 501, 2500, 20000, 20001, 10**8,
                     2**63 - 1, 2**63, -(2**63), 10**30, 10**400]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, 1e-300, 5e-324, 1e300, 1.7976931348623157e308, 0.5, 1.5,
                     2.5, 4.0, 15.0, 60.0, float("nan"), float("inf"), -float("inf")]),
)
scalars = st.one_of(
    small_numbers,
    st.integers(),
    st.booleans(),
    st.sampled_from(WORDS),
    st.text(max_size=12),
    st.datetimes(), st.dates(), st.times(),
    st.datetimes(timezones=st.just(_dt.timezone.utc)),
)
values = st.recursive(
    scalars,
    lambda inner: st.one_of(st.lists(inner, max_size=4),
                            st.dictionaries(names, inner, max_size=4)),
    max_leaves=10)
# Values that are often right or nearly right for a key: numbers, pairs, words.
near_values = st.one_of(small_numbers, st.sampled_from(WORDS), st.booleans(),
                        st.lists(small_numbers, min_size=0, max_size=3),
                        st.lists(st.sampled_from(WORDS), max_size=3))
side_tables = st.one_of(
    st.fixed_dictionaries({"type": st.sampled_from(["dirichlet", "neumann"])},
                          optional={"temperature": near_values, "heat_flux": near_values}),
    st.dictionaries(st.sampled_from(SIDE_KEYS), near_values, max_size=3),
    values)


FACTORS = [0.0, -1.0, 1e-300, 1e-12, 1e-3, 0.1, 0.5, 0.9, 1.0, 1.0, 1.0, 1.5, 2.0, 10.0,
           1e3, 1e12, 1e300, float("inf"), float("nan")]
DEFAULTS = {s: dataclasses.asdict(cls()) for s, cls in SECTION_KEYS.items()}
DEFAULTS["conductivity"].update(std=5.0)


@st.composite
def plausible(draw, section, key):
    """A value of the key's type near its default, or at the edges of its range."""
    default = DEFAULTS[section].get(key)
    if key == "kl_terms":
        default = 4
    if isinstance(default, bool):
        return draw(st.booleans())
    if isinstance(default, int):
        return draw(st.one_of(st.integers(-2, 2 * default + 3),
                              st.sampled_from([0, 1, 2, 12, 13, 100, 500, 501, 20000, 20001,
                                               10**8, 10**8 + 1, 2**63 - 1, 2**63])))
    if isinstance(default, float):
        return default * draw(st.sampled_from(FACTORS))
    if isinstance(default, tuple) and default and isinstance(default[0], float):
        fx, fy = draw(st.sampled_from(FACTORS)), draw(st.sampled_from(FACTORS))
        return draw(st.sampled_from([[default[0] * fx, default[1] * fy], default[0] * fx,
                                     [default[0] * fx]]))
    if isinstance(default, tuple):
        return draw(st.lists(st.sampled_from(WORDS), max_size=4))
    if isinstance(default, str):
        return draw(st.sampled_from(WORDS))
    # optional keys without a default (dt, threshold, kl_energy, batch_size, ...)
    return draw(st.one_of(st.integers(-1, 70), st.floats(-1.0, 100.0),
                          st.sampled_from(FACTORS), st.sampled_from(WORDS)))


@st.composite
def mutation(draw):
    """(path, value), or (path, None) for a deletion."""
    kind = draw(st.integers(0, 19))
    section = draw(st.sampled_from(sorted(KEYS)))
    if kind == 0:                                   # an unknown or top-level key
        return [draw(names)], draw(values)
    if kind == 1:
        key = draw(st.sampled_from(["name", "description"]))
        return [key], draw(st.one_of(st.text(max_size=10), values))
    if kind == 2:                                   # a whole section
        return [section], draw(st.one_of(values, st.none()))
    if section == "boundary":
        side = draw(st.sampled_from(schema.SIDES))
        if kind < 8:
            return [section, side], draw(side_tables)
        return [section, side, draw(st.sampled_from(SIDE_KEYS))], draw(
            st.one_of(near_values, st.floats(-300.0, 1e6), st.none()))
    if kind == 3:                                   # an unknown key in a section
        return [section, draw(names)], draw(values)
    key = draw(st.sampled_from(KEYS[section]))
    if kind == 4:
        return [section, key], draw(st.one_of(values, st.none()))
    if kind == 5:
        return [section, key], draw(near_values)
    return [section, key], draw(plausible(section, key))


def _apply(doc, path, value):
    node = doc
    for part in path[:-1]:
        nxt = node.get(part)
        if not isinstance(nxt, dict):
            nxt = node[part] = {}
        node = nxt
    if value is None:
        node.pop(path[-1], None)
    else:
        node[path[-1]] = value


@st.composite
def documents(draw):
    if draw(st.integers(0, 5)) == 0:
        return draw(st.dictionaries(names, values, max_size=5))
    doc = copy.deepcopy(draw(st.sampled_from(BASES)))
    for path, value in draw(st.lists(mutation(), min_size=1, max_size=5)):
        _apply(doc, path, value)
    return doc


def _loads_or_case_error(*args):
    try:
        case = load_case(*args)
    except CaseError as err:
        msg = str(err)
        assert err.key and msg.startswith("case key '") and "\n" not in msg, msg
        return None
    assert isinstance(case, Case)
    return case


@SETTINGS
@given(doc=documents())
def test_random_documents_load_or_raise_case_error(doc):
    case = _loads_or_case_error(doc)
    if case is not None:
        # an accepted case is writable as TOML and reads back unchanged
        assert load_case(tomllib.loads(case.to_toml())) == case


# ------------------------------------------------------------------ --set strings
dotted_keys = st.one_of(
    st.sampled_from([f"{s}.{k}" for s, ks in KEYS.items() for k in ks]
                    + [f"boundary.{s}.{k}" for s in schema.SIDES for k in SIDE_KEYS]
                    + ["name", "description", "domain", "boundary.left"]),
    st.text(max_size=15))
toml_pieces = st.one_of(
    st.sampled_from(["1", "-1", "0", "1e400", "-1e400", "nan", "inf", "-inf", "+inf",
                     "1_000", "0x10", "0o7", "0b1", "1.", ".5", "[", "]", "[1,", "[1, 2]",
                     "[0.1, 0.06]", "[[1]]", "{", "}", "{a=1}", '{type="dirichlet"}',
                     '{type = "dirichlet", temperature = 20.0}', "true", "false", "True",
                     '"', '"x"', "'x'", '"""', "1979-05-27", "07:32:00",
                     "1979-05-27T07:32:00Z", "#", "=", ".", ",", " ", "\n", "\\", "99" * 30,
                     "crank-nicolson", "monte-carlo", "galerkin", "sobol", "smolyak"]),
    st.text(max_size=6))
set_values = st.one_of(st.lists(toml_pieces, max_size=4).map("".join), st.text(max_size=20))


@SETTINGS
@given(key=dotted_keys, value=set_values, sep=st.sampled_from(["=", "=", " = ", ""]),
       base=st.sampled_from(["paper-dirichlet", "paper-neumann"]))
def test_random_set_strings_only_raise_case_error(key, value, sep, base):
    _loads_or_case_error(base, [f"{key}{sep}{value}"])
