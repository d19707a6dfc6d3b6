"""Scene files: validation errors name the file, the key and the reason; every built-in
scene loads and runs in 2D and 3D; lattice sampling fills the right number of particles;
to_toml() round-trips.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import tomli_w

import sphfluid
from sphfluid.scenes import SceneError, loads
from sphfluid.scenes.sampling import lattice_in_box, sample_fluid


def scene_table(dim=2, domain=((0.0, 0.0), (1.0, 1.0)), fluids=(), obstacles=(), **parameters) -> dict:
    """A scene as the TOML table a file would hold; keyword args become [parameters]."""
    table = {"dimension": dim, "domain": {"lower": [float(c) for c in domain[0]], "upper": [float(c) for c in domain[1]]},
             "fluid": [dict(f) for f in fluids], "parameters": dict(parameters)}
    if obstacles:
        table["obstacle"] = [dict(o) for o in obstacles]
    return table


def scene_text(dim=2, domain=((0.0, 0.0), (1.0, 1.0)), fluids=(), obstacles=(), parameters=None) -> str:
    return tomli_w.dumps(scene_table(dim, domain, fluids, obstacles, **(parameters or {})))


BASE_2D = """\
dimension = 2
[domain]
lower = [0.0, 0.0]
upper = [1.0, 1.0]
[[fluid]]
shape = "box"
lower = [0.0, 0.0]
upper = [0.5, 0.5]
"""


def replace(text: str, old: str, new: str) -> str:
    assert old in text, old
    return text.replace(old, new, 1)


# (description, scene text, the key the error must name)
MISTAKES = [
    ("not TOML", "dimension = = 2", "(syntax)"),
    ("unknown top-level key", "colour = 'blue'\n" + BASE_2D, "colour"),
    ("no dimension", replace(BASE_2D, "dimension = 2\n", ""), "dimension"),
    ("dimension 4", replace(BASE_2D, "dimension = 2", "dimension = 4"), "dimension"),
    ("dimension true", replace(BASE_2D, "dimension = 2", "dimension = true"), "dimension"),
    ("dimension as a string", replace(BASE_2D, "dimension = 2", 'dimension = "2"'), "dimension"),
    ("unknown solver", "solver = 'sph9000'\n" + BASE_2D, "solver"),
    ("negative end time", "end_time = -1.0\n" + BASE_2D, "end_time"),
    ("zero end time", "end_time = 0\n" + BASE_2D, "end_time"),
    ("end time not a number", "end_time = 'soon'\n" + BASE_2D, "end_time"),
    ("name not a string", "name = 3\n" + BASE_2D, "name"),
    ("no domain", "dimension = 2\n[[fluid]]\nshape = 'box'\nlower = [0.0, 0.0]\nupper = [0.5, 0.5]\n", "domain"),
    ("domain corner of the wrong length", replace(BASE_2D, "lower = [0.0, 0.0]\nupper = [1.0, 1.0]",
                                                  "lower = [0.0, 0.0, 0.0]\nupper = [1.0, 1.0]"), "domain.lower"),
    ("domain corner missing", replace(BASE_2D, "upper = [1.0, 1.0]\n", ""), "domain.upper"),
    ("domain upper below lower", replace(BASE_2D, "upper = [1.0, 1.0]", "upper = [1.0, -1.0]"), "domain.upper"),
    ("unknown domain key", replace(BASE_2D, "[domain]\n", "[domain]\nperiodic = true\n"), "domain.periodic"),
    ("domain corner with a string", replace(BASE_2D, "upper = [1.0, 1.0]", "upper = [1.0, 'a']"), "domain.upper"),
    ("no fluid", BASE_2D.split("[[fluid]]")[0], "fluid"),
    ("unknown fluid shape", replace(BASE_2D, 'shape = "box"', 'shape = "blob"'), "fluid[0].shape"),
    ("sphere in 2D", replace(BASE_2D, 'shape = "box"\nlower = [0.0, 0.0]\nupper = [0.5, 0.5]',
                              'shape = "sphere"\ncenter = [0.5, 0.5]\nradius = 0.1'), "fluid[0].shape"),
    ("circle without radius", replace(BASE_2D, 'shape = "box"\nlower = [0.0, 0.0]\nupper = [0.5, 0.5]',
                                      'shape = "circle"\ncenter = [0.5, 0.5]'), "fluid[0].radius"),
    ("negative radius", replace(BASE_2D, 'shape = "box"\nlower = [0.0, 0.0]\nupper = [0.5, 0.5]',
                                'shape = "circle"\ncenter = [0.5, 0.5]\nradius = -0.1'), "fluid[0].radius"),
    ("unknown fluid key", BASE_2D + "temperature = 20.0\n", "fluid[0].temperature"),
    ("fluid box inverted", replace(BASE_2D, "upper = [0.5, 0.5]", "upper = [0.5, -0.5]"), "fluid[0].upper"),
    ("fluid outside the domain", replace(BASE_2D, "lower = [0.0, 0.0]\nupper = [0.5, 0.5]",
                                         "lower = [2.0, 2.0]\nupper = [3.0, 3.0]"), "fluid[0]"),
    ("fluid velocity of the wrong length", BASE_2D + "velocity = [1.0, 0.0, 0.0]\n", "fluid[0].velocity"),
    ("second fluid block wrong", BASE_2D + "[[fluid]]\nshape = 'box'\nlower = [0.0]\nupper = [0.1, 0.1]\n",
     "fluid[1].lower"),
    ("unknown obstacle shape", BASE_2D + "[[obstacle]]\nshape = 'torus'\n", "obstacle[0].shape"),
    ("plane in 2D", BASE_2D + "[[obstacle]]\nshape = 'plane'\npoint = [0.0, 0.0]\nnormal = [0.0, 1.0]\n",
     "obstacle[0].shape"),
    ("non-convex polygon", BASE_2D + "[[obstacle]]\nshape = 'polygon'\n"
                                     "vertices = [[0.6, 0.6], [0.9, 0.6], [0.7, 0.7], [0.9, 0.9], [0.6, 0.9]]\n",
     "obstacle[0].vertices"),
    ("polygon with two vertices", BASE_2D + "[[obstacle]]\nshape = 'polygon'\nvertices = [[0.6, 0.6], [0.9, 0.6]]\n",
     "obstacle[0].vertices"),
    ("polygon vertex of the wrong length", BASE_2D + "[[obstacle]]\nshape = 'polygon'\n"
                                                     "vertices = [[0.6, 0.6], [0.9, 0.6, 0.0], [0.7, 0.9]]\n",
     "obstacle[0].vertices[1]"),
    ("obstacle box inverted", BASE_2D + "[[obstacle]]\nshape = 'box'\nlower = [0.6, 0.6]\nupper = [0.5, 0.9]\n",
     "obstacle[0].upper"),
    ("obstacle with an unknown key", BASE_2D + "[[obstacle]]\nshape = 'circle'\ncenter = [0.7, 0.7]\nradius = 0.1\n"
                                               "friction = 0.3\n", "obstacle[0].friction"),
    ("unknown parameter", BASE_2D + "[parameters]\nviscosty = 1.0\n", "parameters.viscosty"),
    ("parameter out of range", BASE_2D + "[parameters]\nviscosity = -1.0\n", "parameters.viscosity"),
    ("parameter of the wrong type", BASE_2D + "[parameters]\nviscosity = 'thick'\n", "parameters.viscosity"),
    ("gravity with 3 components in 2D", BASE_2D + "[parameters]\ngravity = [0.0, -9.81, 0.0]\n",
     "parameters.gravity"),
    ("parameters not a table", "parameters = 3\n" + BASE_2D, "parameters"),
    ("frame rate zero", BASE_2D + "[output]\nframe_rate = 0.0\n", "output.frame_rate"),
    ("unknown output format", BASE_2D + "[output]\nformats = ['gif89']\n", "output.formats"),
    ("unknown output key", BASE_2D + "[output]\nfolder = 'x'\n", "output.folder"),
    # [[probe]] and [[gauge]] (sphfluid/probes.py)
    ("probe point outside the domain", BASE_2D + "[[probe]]\npoint = [0.5, 1.5]\nquantity = 'pressure'\n",
     "probe[0].point"),
    ("probe point of the wrong length", BASE_2D + "[[probe]]\npoint = [0.5, 0.1, 0.0]\nquantity = 'pressure'\n",
     "probe[0].point"),
    ("probe without a point", BASE_2D + "[[probe]]\nquantity = 'pressure'\n", "probe[0].point"),
    ("probe without a quantity", BASE_2D + "[[probe]]\npoint = [0.5, 0.1]\n", "probe[0].quantity"),
    ("unknown probe quantity", BASE_2D + "[[probe]]\npoint = [0.5, 0.1]\nquantity = ['pressure', 'vorticity']\n",
     "probe[0].quantity"),
    ("probe quantity twice", BASE_2D + "[[probe]]\npoint = [0.5, 0.1]\nquantity = ['speed', 'speed']\n",
     "probe[0].quantity"),
    ("unknown probe key", BASE_2D + "[[probe]]\npoint = [0.5, 0.1]\nquantity = 'pressure'\ncolour = 'red'\n", "probe[0].colour"),
    ("probe rate zero", BASE_2D + "[[probe]]\npoint = [0.5, 0.1]\nquantity = 'pressure'\nrate = 0.0\n", "probe[0].rate"),
    ("probe every not whole", BASE_2D + "[[probe]]\npoint = [0.5, 0.1]\nquantity = 'pressure'\nevery = 2.5\n", "probe[0].every"),
    ("probe rate and every", BASE_2D + "[[probe]]\npoint = [0.5, 0.1]\nquantity = 'pressure'\nrate = 10.0\nevery = 2\n", "probe[0].every"),
    ("probe name not a string", BASE_2D + "[[probe]]\npoint = [0.5, 0.1]\nquantity = 'pressure'\nname = 3\n", "probe[0].name"),
    ("duplicate sensor names", BASE_2D + "[[probe]]\npoint = [0.5, 0.1]\nquantity = 'pressure'\nname = 'a b'\n[[gauge]]\nname = 'a/b'\n"
                                         "start = [0.5, 0.0]\nend = [0.5, 1.0]\n", "gauge[0].name"),
    ("second probe wrong", BASE_2D + "[[probe]]\npoint = [0.5, 0.1]\nquantity = 'pressure'\n[[probe]]\npoint = [0.5, 0.1]\nquantity = 'pressure'\n".replace("0.1]\nquantity = 'pressure'\n[[probe]]\npoint = [0.5, 0.1]",
                                                           "0.1]\nquantity = 'pressure'\n[[probe]]\npoint = [-0.5, 0.1]"),
     "probe[1].point"),
    ("gauge end outside", BASE_2D + "[[gauge]]\nstart = [0.5, 0.0]\nend = [0.5, 1.01]\n", "gauge[0].end"),
    ("gauge without a start", BASE_2D + "[[gauge]]\nend = [0.5, 1.0]\n", "gauge[0].start"),
    ("gauge of zero length", BASE_2D + "[[gauge]]\nstart = [0.5, 0.5]\nend = [0.5, 0.5]\n", "gauge[0].end"),
    ("gauge with a quantity", BASE_2D + "[[gauge]]\nstart = [0.5, 0.0]\nend = [0.5, 1.0]\nquantity = 'level'\n",
     "gauge[0].quantity"),
    ("probe not a table", "probe = 3\n" + BASE_2D, "probe"),
]


@pytest.mark.parametrize("what,text,key", MISTAKES, ids=[m[0] for m in MISTAKES])
def test_mistakes_name_source_key_and_reason(what, text, key):
    with pytest.raises(SceneError) as info:
        loads(text, source="x.toml")
    err = info.value
    assert err.source == "x.toml"
    assert err.key == key, f"{what}: expected key {key!r}, got {err.key!r} ({err.reason})"
    assert isinstance(err.reason, str) and len(err.reason) > 5
    assert str(err).startswith("x.toml: ")  # the message a user sees names the file first


def test_the_base_scene_of_the_mistakes_is_valid():
    """Otherwise the tests above could pass for the wrong reason."""
    scene = loads(BASE_2D, source="x.toml")
    assert scene.dim == 2 and len(scene.fluids) == 1


@pytest.mark.parametrize("value", ("inf", "nan"))
def test_non_finite_integer_parameter_is_a_scene_error(value):
    """The scene loader must turn every bad value into a SceneError (the CLI's exit code 2)."""
    with pytest.raises(SceneError) as info:
        loads(BASE_2D + f"[parameters]\nreorder_interval = {value}\n", source="x.toml")
    assert info.value.key == "parameters.reorder_interval"


def test_float_dimension_is_refused():
    """scene.py takes an integer dimension only (2.0 is a TOML float): a SceneError naming the key."""
    with pytest.raises(SceneError) as info:
        loads(replace(BASE_2D, "dimension = 2", "dimension = 2.0"), source="x.toml")
    assert info.value.key == "dimension" and "2.0" in info.value.reason


def test_dim_argument_must_match_a_file(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(BASE_2D)
    assert sphfluid.scenes.load(path).dim == 2
    with pytest.raises(SceneError) as info:
        sphfluid.scenes.load(path, dim=3)
    assert info.value.key == "dimension" and info.value.source == str(path)


def test_missing_file_and_unknown_name(tmp_path):
    with pytest.raises(SceneError) as info:
        sphfluid.scenes.load(tmp_path / "nope.toml")
    assert info.value.key == "(file)"
    with pytest.raises(SceneError):
        sphfluid.scenes.load("no-such-scene")


# --- the built-in library -------------------------------------------------------------------

NAMES = sphfluid.scenes.names()
COARSE = {2: 0.03, 3: 0.06}


def test_library_lists_the_default_first():
    assert NAMES[0] == sphfluid.scenes.DEFAULT_SCENE == "dam-break"
    assert len(NAMES) == len(set(NAMES))


@pytest.mark.parametrize("dim", (2, 3))
@pytest.mark.parametrize("name", NAMES)
def test_builtin_scene_loads_and_runs(name, dim):
    scene = sphfluid.scenes.load(name, dim)
    assert scene.dim == dim and scene.name == name
    assert scene.description  # shown by `sphfluid scenes`
    for k in ("lower", "upper"):
        assert len(getattr(scene, f"domain_{k}")) == dim
    sim = sphfluid.Simulation.from_scene(name, dim=dim, particle_spacing=COARSE[dim])
    x = sim.state.x
    assert x.shape[1] == dim and x.shape[0] > 0
    # sampling drops sites in solids and outside the walls
    assert not sim.geometry.outside_domain(x).any()
    assert not sim.geometry.inside_obstacle(x).any()
    sim.run(steps=5)  # smoke: raises UnstableSimulation if the scene's parameters blow up
    assert np.isfinite(sim.state.x).all() and sim.state.step == 5


@pytest.mark.parametrize("dim", (2, 3))
@pytest.mark.parametrize("name", NAMES)
def test_builtin_scene_round_trips_through_toml(name, dim):
    scene = sphfluid.scenes.load(name, dim)
    again = loads(scene.to_toml(), source="again.toml")
    assert again.to_dict() == scene.to_dict()


# --- sampling ------------------------------------------------------------------------------------


@pytest.mark.parametrize("extent,dx,expected", (
    ((0.4, 0.8), 0.02, (20, 40)),  # multiples of dx: L / dx per axis
    ((0.41, 0.8), 0.02, (20, 40)),  # not a multiple: floor(L / dx), centred
    ((1.0, 0.3, 0.6), 0.05, (20, 6, 12)),
    ((0.3, 0.3), 0.1, (3, 3)),  # 0.3 / 0.1 is 2.9999999999999996 in floating point: still 3
))
def test_box_lattice_count(extent, dx, expected):
    lower = np.full(len(extent), 0.1)
    upper = lower + np.array(extent)
    pts = lattice_in_box(lower, upper, dx)
    assert pts.shape == (int(np.prod(expected)), len(extent))
    # inside the block, at least dx/2 from its faces, and spaced dx apart per axis
    assert np.all(pts >= lower + 0.5 * dx - 1e-12) and np.all(pts <= upper - 0.5 * dx + 1e-12)
    for d, n in enumerate(expected):
        axis = np.unique(np.round(pts[:, d] / dx, 6))
        assert axis.size == n
        np.testing.assert_allclose(np.diff(np.unique(pts[:, d])), dx, rtol=1e-9)
    # centred: the margins on both sides are equal
    np.testing.assert_allclose(pts.min(axis=0) - lower, upper - pts.max(axis=0), atol=1e-12)


@pytest.mark.parametrize("dim,radius,dx", ((2, 0.2, 0.01), (2, 0.13, 0.005), (3, 0.2, 0.02)))
def test_circle_and_sphere_fill_their_volume(dim, radius, dx):
    shape = "circle" if dim == 2 else "sphere"
    center = [0.5] * dim
    scene = loads(scene_text(dim, domain=((0.0,) * dim, (1.0,) * dim),
                             fluids=[{"shape": shape, "center": center, "radius": radius}]), source="x.toml")
    x, v = sample_fluid(scene, dx)
    volume = math.pi * radius**2 if dim == 2 else 4 / 3 * math.pi * radius**3
    # lattice points in a ball: the count error is of order the surface / dx^(dim-1), i.e.
    # a relative error ~ dim * dx / r: 5 % (2D, r/dx = 20), 3 % (3D, r/dx = 10 cubed is coarse);
    # "within a few %" (brief), 5 % in both
    assert x.shape[0] == pytest.approx(volume / dx**dim, rel=0.05)
    assert np.all(np.linalg.norm(x - center, axis=1) <= radius + 1e-12)
    np.testing.assert_array_equal(v, 0.0)


def test_sampling_drops_obstacles_and_does_not_double_overlaps():
    dx = 0.02
    box = {"shape": "box", "lower": [0.0, 0.0], "upper": [0.4, 0.4]}
    one = loads(scene_text(2, fluids=[box]), source="x.toml")
    two = loads(scene_text(2, fluids=[box, box]), source="x.toml")  # the same block twice
    n1 = sample_fluid(one, dx)[0].shape[0]
    assert n1 == 20 * 20
    assert sample_fluid(two, dx)[0].shape[0] == n1
    hole = loads(scene_text(2, fluids=[box], obstacles=[{"shape": "box", "lower": [0.0, 0.0], "upper": [0.2, 0.2]}]),
                 source="x.toml")
    x = sample_fluid(hole, dx)[0]
    assert x.shape[0] == 20 * 20 - 10 * 10  # a quarter of the sites lie in the obstacle
    assert not hole.geometry().inside_obstacle(x).any()


def test_fluid_velocity_is_sampled():
    scene = loads(scene_text(2, fluids=[{"shape": "box", "lower": [0.0, 0.0], "upper": [0.2, 0.2],
                                         "velocity": [1.5, -0.5]}]), source="x.toml")
    x, v = sample_fluid(scene, 0.02)
    assert v.shape == x.shape
    np.testing.assert_array_equal(v, np.broadcast_to([1.5, -0.5], v.shape))


def test_scene_round_trips_with_every_feature():
    text = scene_text(2, domain=((0.0, -1.0), (2.0, 1.0)),
                      fluids=[{"shape": "box", "lower": [0.0, -1.0], "upper": [0.5, 0.0], "velocity": [1.0, 0.0]},
                              {"shape": "circle", "center": [1.0, 0.5], "radius": 0.2}],
                      obstacles=[{"shape": "circle", "center": [1.5, 0.0], "radius": 0.1},
                                 {"shape": "box", "lower": [1.7, -1.0], "upper": [1.8, -0.5]},
                                 {"shape": "polygon", "vertices": [[0.6, -1.0], [0.9, -1.0], [0.9, -0.7]]}],
                      parameters={"viscosity": 2.5, "gravity": [0.0, -1.0], "reorder_interval": 10})
    scene = loads(text, source="x.toml")
    again = loads(scene.to_toml(), source="again.toml")
    assert again.to_dict() == scene.to_dict()
    assert again.parameters == {"viscosity": 2.5, "gravity": (0.0, -1.0), "reorder_interval": 10}
    # the geometry it builds is the same too
    g1, g2 = scene.geometry(), again.geometry()
    for name in ("lower", "upper", "planes", "poly_start", "spheres"):
        np.testing.assert_array_equal(getattr(g1, name), getattr(g2, name))
    # to_toml(params) writes the resolved parameters instead of the file's own
    resolved = loads(scene.to_toml({"viscosity": 7.0}), source="r.toml")
    assert resolved.parameters == {"viscosity": 7.0}


def test_probes_and_gauges_round_trip_with_safe_names():
    text = BASE_2D + """
[[probe]]
name = "wall p1 (left)"
point = [0.0, 0.05]
quantity = ["pressure", "velocity"]
rate = 200.0
[[probe]]
point = [0.25, 0.25]
quantity = "density"
every = 3
[[gauge]]
name = "h1"
start = [0.3, 0.0]
end = [0.3, 1.0]
"""
    scene = loads(text, source="x.toml")
    assert [p["name"] for p in scene.probes] == ["wall_p1__left_", "probe1"]
    assert scene.probes[0]["quantity"] == ["pressure", "velocity"] and scene.probes[1]["quantity"] == ["density"]
    assert scene.probes[0]["rate"] == 200.0 and scene.probes[1]["every"] == 3
    assert scene.gauges == [{"name": "h1", "start": (0.3, 0.0), "end": (0.3, 1.0)}]
    again = loads(scene.to_toml(), source="again.toml")
    assert again.probes == scene.probes and again.gauges == scene.gauges
    assert "probe" not in loads(BASE_2D).to_dict()  # scenes without sensors write no empty tables
