"""Parameters: one declaration each, validated everywhere (API, --set text, scene files)."""

from __future__ import annotations

import math

import pytest

import sphfluid
from sphfluid import ParameterError, Params
from sphfluid import params as P

ALL = P.all_parameters()


def test_names_are_unique_and_documented():
    names = [p.name for p in ALL]
    assert len(names) == len(set(names))
    for p in ALL:
        assert p.doc, p.name
        assert p.unit or p.kind == "bool", p.name  # dimensionless numbers say "1"; switches have no unit
        assert p.kind in ("float", "int", "bool", "vector"), p.name
        assert p.low <= p.high, p.name


#: Documented defaults, written out with their physical source (not read back from the
#: declarations): water at about 20 C, and standard gravity rounded to 9.81 m/s^2.
WATER = {
    "rest_density": 1000.0,  # kg/m^3, water (998.2 at 20 C, rounded as in [MCG03] and SPlisHSPlasH)
    "viscosity": 1.0e-3,  # Pa s, water's dynamic viscosity at 20 C (1.002e-3)
    "surface_tension": 0.0728,  # N/m, water against air at 20 C (72.8 mN/m)
}
#: the pressure solvers' CFL step bound and muller2003's own overrides (docs/solvers.md,
#: solvers/muller2003.py: a fixed 0.2 ms step and 10 Pa s keep the thesis' model stable)
OWN = {"muller2003": {"time_step": 2e-4, "viscosity": 10.0},
       "wcsph": {"time_step": 2e-3}, "pcisph": {"time_step": 2e-3}, "dfsph": {"time_step": 2e-3}}


@pytest.mark.parametrize("dim", (2, 3))
@pytest.mark.parametrize("solver", sorted(OWN))
def test_documented_defaults(dim, solver):
    params = Params(dim, solver=solver)
    expected = {**WATER, **OWN[solver], "gravity": (0.0, -9.81, 0.0)[:dim]}
    for name, value in expected.items():
        assert getattr(params, name) == value, name


@pytest.mark.parametrize("dim", (2, 3))
@pytest.mark.parametrize("solver", sphfluid.solvers.names())
def test_every_default_is_in_its_declared_range_and_type(dim, solver):
    """Whatever a solver overrides, the value it starts with must pass its own declaration."""
    params = Params(dim, solver=solver)
    for decl in ALL:
        value = getattr(params, decl.name)
        assert decl.validate(value, dim) == value, decl.name
        if decl.kind == "vector":
            assert len(value) == dim and all(decl.low <= c <= decl.high for c in value), decl.name
        elif decl.kind == "int":
            assert isinstance(value, int) and not isinstance(value, bool) and decl.low <= value <= decl.high
        elif decl.kind == "float":
            assert isinstance(value, float) and decl.low <= value <= decl.high, decl.name
        else:
            assert isinstance(value, bool), decl.name


def test_gravity_defaults_point_down_along_y():
    assert Params(2).gravity == (0.0, -9.81)
    assert Params(3).gravity == (0.0, -9.81, 0.0)


def test_unknown_names_raise_with_the_name():
    params = Params(2)
    for call in (lambda: params.set("viscosty", 1.0), lambda: params.set_from_text("viscosty=1"),
                 lambda: params["viscosty"], lambda: Params(2, {"viscosty": 1.0})):
        with pytest.raises(ParameterError) as info:
            call()
        assert info.value.key == "viscosty"
        assert "viscosity" in info.value.reason  # the did-you-mean hint
    with pytest.raises(ParameterError):
        params.viscosty = 1.0  # attribute assignment validates too
    with pytest.raises(AttributeError):
        params.viscosty  # noqa: B018  - reading an unknown attribute


@pytest.mark.parametrize("decl", [p for p in ALL if p.kind in ("float", "int")], ids=lambda p: p.name)
def test_out_of_range_values_raise(decl):
    params = Params(2)
    span = max(abs(decl.high - decl.low), 1.0)
    for bad in (decl.low - 0.5 * span, decl.high + 0.5 * span, decl.high * 10 + 1):
        if decl.kind == "int":
            bad = int(bad)
        if decl.low <= bad <= decl.high:
            continue
        with pytest.raises(ParameterError) as info:
            params.set(decl.name, bad)
        assert info.value.key == decl.name
    # the edges themselves are valid
    params.set(decl.name, decl.low if decl.kind == "float" else int(decl.low))
    params.set(decl.name, decl.high if decl.kind == "float" else int(decl.high))


@pytest.mark.parametrize("bad", (math.nan, math.inf, -math.inf))
def test_non_finite_floats_raise(bad):
    with pytest.raises(ParameterError) as info:
        Params(2).set("viscosity", bad)
    assert info.value.key == "viscosity"


@pytest.mark.parametrize("how", ("set", "text"))
@pytest.mark.parametrize("bad", ("inf", "nan"))
def test_non_finite_integers_raise_parameter_error(how, bad):
    params = Params(2)
    with pytest.raises(ParameterError):
        if how == "set":
            params.set("reorder_interval", float(bad))
        else:
            params.set_from_text(f"reorder_interval={bad}")


def test_wrong_types_raise():
    params = Params(2)
    with pytest.raises(ParameterError):
        params.set("viscosity", "thick")
    with pytest.raises(ParameterError):
        params.set("viscosity", True)  # a bool is not a number here
    with pytest.raises(ParameterError):
        params.set("reorder_interval", 2.5)  # not a whole number
    params.set("reorder_interval", 3.0)  # a whole float is fine, and becomes an int
    assert params.reorder_interval == 3 and isinstance(params.reorder_interval, int)


@pytest.mark.parametrize("dim", (2, 3))
def test_vectors_need_dim_components(dim):
    params = Params(dim)
    for wrong in ([0.0] * (dim - 1), [0.0] * (dim + 1), 9.81, "down", [0.0, "a", 0.0][:dim]):
        with pytest.raises(ParameterError) as info:
            params.set("gravity", wrong)
        assert info.value.key == "gravity"
    params.set("gravity", [0, -1, 0][:dim])
    assert params.gravity == tuple([0.0, -1.0, 0.0][:dim])
    with pytest.raises(ParameterError):
        params.set("gravity", [0.0, -2000.0, 0.0][:dim])  # each component is range-checked


def test_set_from_text_parses_numbers_vectors_and_ints():
    params = Params(2)
    params.set_from_text("gravity=0,-1")
    assert params.gravity == (0.0, -1.0)
    params.set_from_text(" viscosity = 2.5e-1 ")
    assert params.viscosity == 0.25
    params.set_from_text("gravity=[0.5, -2]")
    assert params.gravity == (0.5, -2.0)
    params.set_from_text("reorder_interval=10")
    assert params.reorder_interval == 10 and isinstance(params.reorder_interval, int)
    for bad in ("gravity=0,-1,0", "gravity=a,b", "viscosity=thick", "viscosity", "viscosity=-3"):
        with pytest.raises(ParameterError):
            params.set_from_text(bad)
    assert params.viscosity == 0.25 and params.gravity == (0.5, -2.0)  # failed assignments change nothing


def test_version_counts_changes():
    params = Params(2)
    v0 = params.version
    params.viscosity = 1.0
    params.set_from_text("viscosity=2")
    assert params.version == v0 + 2


def test_copy_and_as_dict_are_independent():
    params = Params(2, {"viscosity": 3.0})
    other = params.copy()
    other.viscosity = 4.0
    assert params.viscosity == 3.0
    d = params.as_dict()
    assert d["gravity"] == [0.0, -9.81]  # TOML-ready: lists, not tuples
    assert set(d) == {p.name for p in ALL}


def test_support_radius_is_ratio_times_spacing():
    params = Params(2, {"particle_spacing": 0.02, "smoothing_ratio": 2.5})
    assert params.support_radius == pytest.approx(0.05, rel=1e-15)


def test_markdown_table_lists_every_parameter():
    table = P.markdown_table()
    lines = table.splitlines()
    assert lines[0].startswith("| name |")
    rows = [line for line in lines[2:]]
    assert len(rows) == len(ALL)
    for p, row in zip(ALL, rows):
        assert row.startswith(f"| `{p.name}` |")
        assert row.count("|") - row.count("\\|") == 7  # six columns, escaped pipes in docs aside
    # per solver: only the parameters that solver reads
    for solver in sphfluid.solvers.names():
        sub = P.markdown_table(solver).splitlines()[2:]
        assert len(sub) == len(P.for_solver(solver))


def test_declare_refuses_a_conflicting_redeclaration():
    p = P.declaration("viscosity")
    P.declare(p)  # the same declaration again is harmless
    with pytest.raises(ValueError):
        P.declare(P.Param(p.name, p.unit, 1.0, p.low, p.high, "another meaning"))


def test_each_solver_gets_its_own_defaults_and_keeps_what_was_set():
    """muller2003 needs a short fixed step and a large viscosity; the pressure solvers bound
    their adaptive step by time_step and model water (mu = 1e-3 Pa s). Params() is dfsph's."""
    assert Params(2).solver == sphfluid.solvers.DEFAULT == "dfsph"
    thesis, water = Params(2, solver="muller2003"), Params(2, solver="dfsph")
    assert (thesis.time_step, thesis.viscosity) == (2e-4, 10.0)
    assert (water.time_step, water.viscosity) == (2e-3, 1e-3)
    params = Params(2, {"viscosity": 3.0}, solver="muller2003")
    params.set_from_text("gravity=0,-5")
    params.use_solver("pcisph")
    # what was set stays; every default follows the new solver
    assert (params.viscosity, params.gravity, params.time_step) == (3.0, (0.0, -5.0), 2e-3)
    assert params.explicit() == {"viscosity": 3.0, "gravity": (0.0, -5.0)}
    copy = params.copy()
    copy.use_solver("muller2003")
    assert (copy.viscosity, copy.time_step) == (3.0, 2e-4) and params.time_step == 2e-3


def test_a_simulation_re_defaults_its_parameters_when_the_solver_changes():
    sim = sphfluid.Simulation.from_scene("dam-break", dim=2, particle_spacing=0.05, solver="muller2003",
                                         gravity=(0.0, -3.0))
    assert sim.params.time_step == 2e-4
    sim.reset(solver="dfsph")
    assert (sim.params.solver, sim.params.time_step, sim.params.viscosity) == ("dfsph", 2e-3, 1e-3)
    assert sim.params.gravity == (0.0, -3.0)  # set by the caller: kept


def test_a_solver_subclass_inherits_its_parents_defaults():
    from sphfluid.solvers.muller2003 import Muller2003  # noqa: PLC0415

    class Variant(Muller2003):
        name = "test-variant"

    sphfluid.solvers.register(Variant)  # the registry hands the inherited defaults to params
    try:
        assert (Params(2, solver="test-variant").time_step, Params(2, solver="test-variant").viscosity) == (2e-4, 10.0)
    finally:
        sphfluid.solvers.unregister(Variant.name)
    assert Params(2, solver="test-variant").time_step == 2e-3  # unregistered: the declared default again
    assert Params(2, solver="not-a-solver").time_step == 2e-3  # unknown names get the declared (water's) defaults
