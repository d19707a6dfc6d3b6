"""Scene files (TOML) -> :class:`Scene`, with errors that name the file, the key and the reason.

A scene is the static description of a run: dimension, domain, fluid blocks,
obstacles, solver, parameter overrides, end time and output settings. Format::

    name = "dam-break"            # optional; defaults to the file name
    description = "..."           # optional
    dimension = 2                 # 2 or 3
    solver = "dfsph"              # a name from `sphfluid.solvers.names()`; dfsph if left out
    end_time = 2.0                # s

    [domain]                      # the tank: an axis-aligned box, walls on every side
    lower = [0.0, 0.0]
    upper = [1.6, 1.0]

    [[fluid]]                     # any number of blocks, filled on a square/cubic lattice
    shape = "box"                 # box: lower, upper | circle (2D) / sphere (3D): center, radius
    lower = [0.0, 0.0]
    upper = [0.4, 0.8]
    velocity = [0.0, 0.0]         # optional initial velocity, m/s

    [[obstacle]]                  # any number; 2D: box, circle, polygon; 3D: box, sphere, plane
    shape = "circle"
    center = [0.8, 0.2]
    radius = 0.1
    # polygon: vertices = [[x, y], ...] (convex); plane: point = [...], normal = [...] (into the fluid)

    [parameters]                  # any parameter from `sphfluid params`
    particle_spacing = 0.01

    [output]
    frame_rate = 30.0             # frames per simulated second written by `sphfluid run`
    formats = ["npz"]

    [[probe]]                     # any number: a point sampled during `sphfluid run` (probes.csv)
    name = "wall_p1"              # letters, digits, _ and - (others become _); default probeK
    point = [1.6, 0.05]           # m, inside the domain (a point on a wall is a wall sensor)
    quantity = ["pressure", "velocity"]   # one or a list of: pressure, velocity, speed, density
    rate = 1000.0                 # optional: samples per simulated second (Hz); or every = N steps;
                                  # neither: every step

    [[gauge]]                     # any number: water level along a segment (gauges.csv)
    name = "h1"
    start = [0.3, 0.0]            # m, the level is measured from here ...
    end = [0.3, 1.0]              # ... towards here; both inside the domain
    rate = 100.0                  # optional, as for probes

Unknown keys anywhere are errors, so a typo never silently falls back to a default.
"""

from __future__ import annotations

import copy
import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import tomli_w

from .. import params as P
from .. import safenames as _safenames
from .. import solvers
from .. import vocabulary as _vocabulary
from ..boundary.geometry import Geometry

TOP_KEYS = {"name", "description", "dimension", "solver", "end_time", "domain", "fluid", "obstacle", "parameters",
            "output", "probe", "gauge"}
OUTPUT_KEYS = {"frame_rate", "formats"}
# --- the schema: validation, `sphfluid scenes --show` and the README's shape table read it --------

#: what each top-level key is (the comments of a printed template)
TOP_KEY_DOCS = {
    "name": "names the run folder runs/NAME-<dim>d-<time>: letters, digits, - _ . (at most 64)",
    "description": "free text, shown by `sphfluid scenes`",
    "dimension": "2 or 3",
    "solver": " or ".join([", ".join(n for n in solvers.names() if n != solvers.DEFAULT),
                           f"{solvers.DEFAULT} (the default)"]),
    "end_time": "s of simulated time that `sphfluid run` runs to",
    "domain": "the tank: an axis-aligned box with walls on every side",
    "fluid": "a block filled with particles on a square/cubic lattice (any number)",
    "obstacle": "a solid inside the tank (any number)",
    "parameters": "any parameter of `sphfluid params`; those left out take the solver's defaults",
    "output": "what `sphfluid run` writes",
    "probe": "a point where a quantity is sampled into probes.csv (any number)",
    "gauge": "a line along which the water level is measured into gauges.csv (any number)",
}
OUTPUT_KEY_DOCS = {
    "frame_rate": "frames per simulated second",
    "formats": "frame formats: npz, vtk, ply, hdf5, mp4, gif, surface",
}


@dataclass(frozen=True)
class ShapeKey:
    """One key of a [[fluid]]/[[obstacle]] shape (or of [domain]): its kind, unit and meaning."""

    kind: str  # "vector": dim numbers; "number": one > 0; "points": a list of [x, y]
    unit: str
    doc: str


SHAPE_KEYS = {
    "lower": ShapeKey("vector", "m", "lower corner (smallest coordinates)"),
    "upper": ShapeKey("vector", "m", "upper corner (largest coordinates), above lower in every component"),
    "center": ShapeKey("vector", "m", "centre"),
    "radius": ShapeKey("number", "m", "radius, > 0"),
    "vertices": ShapeKey("points", "m", "corners [[x, y], ...] of a convex polygon, either winding, at least 3"),
    "point": ShapeKey("vector", "m", "a point on the plane"),
    "normal": ShapeKey("vector", "1", "normal out of the solid, into the fluid (any length > 0)"),
    "velocity": ShapeKey("vector", "m/s", "initial velocity of the block's particles (optional, default 0)"),
}
SHAPE_DOCS = {
    "box": "axis-aligned box",
    "circle": "disc",
    "sphere": "ball",
    "polygon": "convex polygon",
    "plane": "half-space: everything on the solid side of a plane",
}
#: section -> dimension -> shape -> its required keys
SHAPES = {
    "fluid": {2: {"box": ("lower", "upper"), "circle": ("center", "radius")},
              3: {"box": ("lower", "upper"), "sphere": ("center", "radius")}},
    "obstacle": {2: {"box": ("lower", "upper"), "circle": ("center", "radius"), "polygon": ("vertices",)},
                 3: {"box": ("lower", "upper"), "sphere": ("center", "radius"), "plane": ("point", "normal")}},
}
#: section -> keys any of its shapes may add
OPTIONAL_KEYS = {"fluid": ("velocity",), "obstacle": ()}
DOMAIN_KEYS = ("lower", "upper")
FLUID_SHAPES = SHAPES["fluid"]
OBSTACLE_SHAPES = SHAPES["obstacle"]
PROBE_KEYS = {"name", "point", "quantity", "rate", "every"}
GAUGE_KEYS = {"name", "start", "end", "rate", "every"}
PROBE_QUANTITIES = _vocabulary.PROBE_QUANTITIES  # what a probe may measure (units: vocabulary.PROBE_UNITS)


class SceneError(ValueError):
    """A scene that cannot be used: which file, which key, and why."""

    def __init__(self, source: str, key: str, reason: str):
        super().__init__(f"{source}: {key}: {reason}")
        self.source = source
        self.key = key
        self.reason = reason


def output_formats() -> tuple[str, ...]:
    """Formats a scene's [output] may name: io/formats.py's, declared in sphfluid/vocabulary.py."""
    return _vocabulary.output_formats()


@dataclass
class Scene:
    """A validated scene. ``raw`` is the resolved TOML table (written into run folders)."""

    name: str
    dim: int
    solver: str
    end_time: float
    domain_lower: tuple
    domain_upper: tuple
    fluids: list[dict]
    obstacles: list[dict]
    parameters: dict[str, Any]
    frame_rate: float = 30.0
    formats: list[str] = field(default_factory=lambda: ["npz"])
    description: str = ""
    source: str = "<scene>"
    probes: list[dict] = field(default_factory=list)  # {name, point, quantity: [..], rate?, every?}
    gauges: list[dict] = field(default_factory=list)  # {name, start, end, rate?, every?}

    # --- geometry --------------------------------------------------------------------
    def geometry(self) -> Geometry:
        g = Geometry(np.array(self.domain_lower), np.array(self.domain_upper))
        for ob in self.obstacles:
            shape = ob["shape"]
            if shape == "box":
                g.add_box(ob["lower"], ob["upper"])
            elif shape in ("circle", "sphere"):
                g.add_sphere(ob["center"], ob["radius"])
            elif shape == "polygon":
                g.add_polygon(ob["vertices"])
            elif shape == "plane":
                g.add_plane(ob["point"], ob["normal"])
        return g

    def to_dict(self, params: dict[str, Any] | None = None) -> dict:
        """The scene as a TOML-ready table; ``params``, if given, replaces [parameters]."""
        d = {
            "name": self.name,
            "description": self.description,
            "dimension": self.dim,
            "solver": self.solver,
            "end_time": self.end_time,
            "domain": {"lower": list(self.domain_lower), "upper": list(self.domain_upper)},
            "fluid": [_plain(f) for f in self.fluids],
            "obstacle": [_plain(o) for o in self.obstacles],
            "parameters": _plain(dict(self.parameters if params is None else params)),
            "output": {"frame_rate": self.frame_rate, "formats": list(self.formats)},
        }
        if not d["obstacle"]:
            del d["obstacle"]
        if self.probes:
            d["probe"] = [_plain(p) for p in self.probes]
        if self.gauges:
            d["gauge"] = [_plain(g) for g in self.gauges]
        return d

    def to_toml(self, params: dict[str, Any] | None = None) -> str:
        return tomli_w.dumps(self.to_dict(params))

    def with_changes(self, **changes) -> "Scene":
        s = copy.deepcopy(self)
        for k, v in changes.items():
            setattr(s, k, v)
        return s


def _plain(obj):
    if isinstance(obj, dict):
        return {k: _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if isinstance(obj, np.generic):
        return obj.item()
    return obj


# --- parsing and validation -------------------------------------------------------------

def load_file(path: str | Path) -> Scene:
    path = Path(path)
    src = str(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise SceneError(src, "(file)", "no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise SceneError(src, "(file)", f"cannot be read: {exc}") from None
    return loads(text, source=src, default_name=path.stem.replace(".2d", "").replace(".3d", ""))


def loads(text: str, source: str = "<string>", default_name: str = "scene") -> Scene:
    try:
        table = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SceneError(source, "(syntax)", f"not valid TOML: {exc}") from None
    return from_dict(table, source=source, default_name=default_name)


def from_dict(table: dict, source: str = "<dict>", default_name: str = "scene") -> Scene:
    v = _Validator(source)
    v.keys(table, TOP_KEYS, "")
    dim = table.get("dimension")
    if dim is None:
        raise SceneError(source, "dimension", "missing; set dimension = 2 or dimension = 3")
    if isinstance(dim, bool) or not isinstance(dim, int) or dim not in (2, 3):
        raise SceneError(source, "dimension", f"must be 2 or 3, got {dim!r}")
    name = v.string(table, "name", default_name)
    if "name" in table:  # it names the run folder: nothing in it may lead out of the run root
        if (why := _safenames.problem(name)) is not None:
            raise SceneError(source, "name", why)
    else:
        name = _safenames.slug(default_name)
    description = v.string(table, "description", "")
    solver = v.string(table, "solver", solvers.DEFAULT)
    if solver not in solvers.names():
        raise SceneError(source, "solver", f"unknown solver {solver!r}; choose one of {', '.join(solvers.names())}")
    end_time = v.number(table, "end_time", 2.0, low=0.0, strict_low=True)

    domain = table.get("domain")
    if not isinstance(domain, dict):
        raise SceneError(source, "domain", "missing [domain] table with lower and upper corners")
    v.keys(domain, set(DOMAIN_KEYS), "domain.")
    lower = v.vector(domain, "lower", dim, "domain.")
    upper = v.vector(domain, "upper", dim, "domain.")
    if any(u <= lo for lo, u in zip(lower, upper)):
        raise SceneError(source, "domain.upper", f"must exceed domain.lower in every component ({lower} vs {upper})")

    fluids = v.shapes(table, "fluid", FLUID_SHAPES[dim], dim, required=True)
    for k, f in enumerate(fluids):
        if "velocity" in f:
            f["velocity"] = v.vector(f, "velocity", dim, f"fluid[{k}].")
    obstacles = v.shapes(table, "obstacle", OBSTACLE_SHAPES[dim], dim, required=False)

    raw_params = table.get("parameters", {})
    if not isinstance(raw_params, dict):
        raise SceneError(source, "parameters", "must be a table of name = value")
    parameters = {}
    for key, value in raw_params.items():
        try:
            parameters[key] = P.declaration(key).validate(value, dim)
        except P.ParameterError as exc:
            raise SceneError(source, f"parameters.{exc.key}", exc.reason) from None

    out = table.get("output", {})
    if not isinstance(out, dict):
        raise SceneError(source, "output", "must be a table")
    v.keys(out, OUTPUT_KEYS, "output.")
    frame_rate = v.number(out, "frame_rate", 30.0, low=0.0, strict_low=True, prefix="output.")
    formats = out.get("formats", ["npz"])
    if isinstance(formats, str):
        formats = [formats]
    if not isinstance(formats, list) or not all(isinstance(f, str) for f in formats):
        raise SceneError(source, "output.formats", f"must be a list of format names, got {formats!r}")
    known = output_formats()
    for f in formats:
        if f not in known:
            raise SceneError(source, "output.formats", f"unknown format {f!r}; choose from {', '.join(known)}")

    probe_list, gauge_list = _sensors(v, table, dim, lower, upper)
    scene = Scene(name=name, dim=dim, solver=solver, end_time=end_time, domain_lower=lower, domain_upper=upper,
                  fluids=fluids, obstacles=obstacles, parameters=parameters, frame_rate=frame_rate,
                  formats=list(formats), description=description, source=source, probes=probe_list,
                  gauges=gauge_list)
    _check_geometry(scene)
    return scene


def safe_name(name: str) -> str:
    """A sensor name usable in file and column names: letters, digits, _ and - kept, the rest _."""
    return re.sub(r"[^A-Za-z0-9_-]", "_", name)


def _sensors(v: "_Validator", table: dict, dim: int, lower, upper) -> tuple[list[dict], list[dict]]:
    """[[probe]] and [[gauge]] entries: names made safe and unique, points inside the domain."""
    lo, hi = np.array(lower), np.array(upper)
    seen: dict[str, str] = {}
    out: dict[str, list[dict]] = {"probe": [], "gauge": []}
    for key, allowed, points in (("probe", PROBE_KEYS, ("point",)), ("gauge", GAUGE_KEYS, ("start", "end"))):
        items = table.get(key, [])
        if isinstance(items, dict):
            items = [items]
        if not isinstance(items, list):
            v.fail(key, f"must be an array of tables ([[{key}]])")
        for k, item in enumerate(items):
            where = f"{key}[{k}]."
            if not isinstance(item, dict):
                v.fail(f"{key}[{k}]", "must be a table")
            v.keys(item, allowed, where)
            raw = item.get("name", f"{key}{k}")
            if not isinstance(raw, str):
                v.fail(where + "name", f"must be a string, got {raw!r}")
            name = safe_name(raw.strip())
            if not name:
                v.fail(where + "name", "must not be empty")
            if name in seen:
                v.fail(where + "name", f"{name!r} is already the name of {seen[name]} (names must be unique "
                                       "among probes and gauges, after unsafe characters become _)")
            seen[name] = f"{key}[{k}]"
            res: dict[str, Any] = {"name": name}
            for pkey in points:
                pt = v.vector(item, pkey, dim, where)
                if np.any(np.array(pt) < lo) or np.any(np.array(pt) > hi):
                    v.fail(where + pkey, f"{list(pt)} lies outside the domain [{list(lower)}, {list(upper)}]")
                res[pkey] = pt
            if key == "gauge" and res["start"] == res["end"]:
                v.fail(where + "end", "must differ from start (a gauge measures along the segment start -> end)")
            if key == "probe":
                if "quantity" not in item:
                    v.fail(where + "quantity", f"missing; one or a list of: {', '.join(PROBE_QUANTITIES)}")
                q = item["quantity"]
                qs = [q] if isinstance(q, str) else q
                if not isinstance(qs, list) or not qs or not all(isinstance(x, str) for x in qs):
                    v.fail(where + "quantity", f"must be a name or a non-empty list of names, got {q!r}")
                for x in qs:
                    if x not in PROBE_QUANTITIES:
                        v.fail(where + "quantity", f"unknown quantity {x!r}; choose from {', '.join(PROBE_QUANTITIES)}")
                if len(set(qs)) != len(qs):
                    v.fail(where + "quantity", f"names a quantity twice: {qs!r}")
                res["quantity"] = list(qs)
            if "rate" in item and "every" in item:
                v.fail(where + "every", "give rate (Hz) or every (steps), not both")
            if "rate" in item:
                res["rate"] = v.number(item, "rate", None, low=0.0, strict_low=True, prefix=where)
            if "every" in item:
                n = item["every"]
                if isinstance(n, bool) or not isinstance(n, int) or n < 1:
                    v.fail(where + "every", f"must be a whole number of steps >= 1, got {n!r}")
                res["every"] = n
            out[key].append(res)
    return out["probe"], out["gauge"]


def _check_geometry(scene: Scene) -> None:
    lo, hi = np.array(scene.domain_lower), np.array(scene.domain_upper)
    for k, f in enumerate(scene.fluids):
        if f["shape"] == "box":
            a, b = np.array(f["lower"]), np.array(f["upper"])
            if np.any(b <= a):
                raise SceneError(scene.source, f"fluid[{k}].upper", "must exceed lower in every component")
        else:
            a = np.array(f["center"]) - f["radius"]
            b = np.array(f["center"]) + f["radius"]
        if np.any(b <= lo) or np.any(a >= hi):
            raise SceneError(scene.source, f"fluid[{k}]", "lies entirely outside the domain")
    for k, ob in enumerate(scene.obstacles):
        if ob["shape"] == "box" and np.any(np.array(ob["upper"]) <= np.array(ob["lower"])):
            raise SceneError(scene.source, f"obstacle[{k}].upper", "must exceed lower in every component")
        if ob["shape"] == "polygon":
            vert = np.array(ob["vertices"])
            if not _convex(vert):
                raise SceneError(scene.source, f"obstacle[{k}].vertices",
                                 "the polygon must be convex with at least 3 distinct vertices")
        if ob["shape"] == "plane" and np.linalg.norm(ob["normal"]) == 0:
            raise SceneError(scene.source, f"obstacle[{k}].normal", "must not be the zero vector")


def _convex(v: np.ndarray) -> bool:
    if v.shape[0] < 3:
        return False
    e = np.roll(v, -1, axis=0) - v
    cross = e[:, 0] * np.roll(e[:, 1], -1) - e[:, 1] * np.roll(e[:, 0], -1)
    return bool(np.all(cross > 0) or np.all(cross < 0))


class _Validator:
    def __init__(self, source: str):
        self.source = source

    def fail(self, key: str, reason: str):
        raise SceneError(self.source, key, reason)

    def keys(self, table: dict, allowed: set, prefix: str) -> None:
        for k in table:
            if k not in allowed:
                self.fail(prefix + k, f"unknown key; allowed here: {', '.join(sorted(allowed))}")

    def string(self, table, key, default):
        value = table.get(key, default)
        if not isinstance(value, str):
            self.fail(key, f"must be a string, got {value!r}")
        return value

    def number(self, table, key, default, low=None, strict_low=False, prefix=""):
        value = table.get(key, default)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            self.fail(prefix + key, f"must be a finite number, got {value!r}")
        if low is not None and (value <= low if strict_low else value < low):
            self.fail(prefix + key, f"must be {'>' if strict_low else '>='} {low:g}, got {value!r}")
        return float(value)

    def vector(self, table, key, dim, prefix=""):
        if key not in table:
            self.fail(prefix + key, f"missing; expected a list of {dim} numbers")
        value = table[key]
        if (not isinstance(value, list) or len(value) != dim
                or not all(isinstance(c, (int, float)) and not isinstance(c, bool) and math.isfinite(c) for c in value)):
            self.fail(prefix + key, f"expected a list of {dim} numbers for a {dim}D scene, got {value!r}")
        return tuple(float(c) for c in value)

    def shapes(self, table, key, shapes: dict, dim: int, required: bool) -> list[dict]:
        items = table.get(key, [])
        if isinstance(items, dict):
            items = [items]
        if not isinstance(items, list):
            self.fail(key, f"must be an array of tables ([[{key}]])")
        if required and not items:
            self.fail(key, f"at least one [[{key}]] block is needed")
        out = []
        for k, item in enumerate(items):
            where = f"{key}[{k}]."
            if not isinstance(item, dict):
                self.fail(f"{key}[{k}]", "must be a table")
            shape = item.get("shape")
            if shape not in shapes:
                self.fail(where + "shape", f"must be one of {', '.join(shapes)} in {dim}D, got {shape!r}")
            fields = shapes[shape]
            extra = OPTIONAL_KEYS.get(key, ())
            self.keys(item, {"shape", *fields, *extra}, where)
            res = {"shape": shape}
            for fname in fields:
                kind = SHAPE_KEYS[fname].kind
                if kind == "vector":
                    res[fname] = self.vector(item, fname, dim, where)
                elif kind == "number":
                    if fname not in item:
                        self.fail(where + fname, f"missing; expected a positive number ({SHAPE_KEYS[fname].unit})")
                    res[fname] = self.number(item, fname, None, low=0.0, strict_low=True, prefix=where)
                elif kind == "points":
                    verts = item.get(fname)
                    if not isinstance(verts, list) or len(verts) < 3:
                        self.fail(where + fname, "expected a list of at least 3 [x, y] points")
                    res[fname] = [self.vector({f"{fname}[{m}]": p}, f"{fname}[{m}]", dim, where)
                                  for m, p in enumerate(verts)]
            for fname in extra:
                if fname in item:
                    res[fname] = item[fname]
            out.append(res)
        return out


def shape_table() -> str:
    """The Markdown tables of the [domain]/[[fluid]]/[[obstacle]] shapes and their keys (README)."""
    rows = ["| section | shape | dimensions | keys |", "|---|---|---|---|",
            f"| `[domain]` | {SHAPE_DOCS['box']} (the walls) | 2D, 3D | {', '.join(f'`{k}`' for k in DOMAIN_KEYS)} |"]
    for section, by_dim in SHAPES.items():
        names = list(dict.fromkeys(n for d in (2, 3) for n in by_dim[d]))
        for shape in names:
            dims = [d for d in (2, 3) if shape in by_dim[d]]
            keys = by_dim[dims[0]][shape]
            text = ", ".join(f"`{k}`" for k in keys)
            if OPTIONAL_KEYS[section]:
                text += ", optional " + ", ".join(f"`{k}`" for k in OPTIONAL_KEYS[section])
            rows.append(f"| `[[{section}]]` | `{shape}`: {SHAPE_DOCS[shape]} | {', '.join(f'{d}D' for d in dims)} "
                        f"| {text} |")
    rows += ["", "| key | value | unit | meaning |", "|---|---|---|---|"]
    kinds = {"vector": "list of 2 or 3 numbers (the dimension)", "number": "number", "points": "list of [x, y]"}
    for k, sk in SHAPE_KEYS.items():
        rows.append(f"| `{k}` | {kinds[sk.kind]} | {sk.unit} | {sk.doc} |")
    return "\n".join(rows)
