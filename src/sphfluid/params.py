"""Every tunable parameter of sphfluid, declared once.

Scene files (``[parameters]``), ``--set key=value``, the Python API
(``sim.params.set(...)``), the docs' parameter table (``sphfluid params``) and the
viewer's sliders are all generated from these declarations, so they cannot disagree.
The core ones are below; each solver module declares its own with :func:`declare`
(``solvers/`` imports them all), and :func:`all_parameters` lists the union.

A default may depend on the solver. The declared ones are water's, for the default solver
(dfsph) and the other pressure solvers; the thesis' muller2003 needs a small fixed step and a
large viscosity to stay stable, and states them in its class's ``parameter_defaults``
(inherited by subclasses), which the solver registry hands to :func:`declare_defaults` when it
registers the class; :class:`Params` is built for one solver and, when the solver changes,
re-defaults every value nobody set (:meth:`Params.use_solver`).

This module is a lower layer than ``solvers/`` and never imports it: the solvers push their
parameters (:func:`declare`), their defaults and the default solver's name
(:func:`declare_defaults`) into it as they are imported, and ``import sphfluid`` imports them
all (docs/architecture.md, "Layers").

Units are SI. Viscosity is the *dynamic* viscosity mu (Pa s), as in Mueller et al.
2003, eq. (14); the kinematic viscosity is nu = mu / rest_density.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Iterable, Iterator

ALL_SOLVERS = "*"


class ParameterError(ValueError):
    """An unknown parameter, or a value of the wrong type, length or range."""

    def __init__(self, key: str, reason: str):
        super().__init__(f"{key}: {reason}")
        self.key = key
        self.reason = reason


@dataclass(frozen=True)
class Param:
    """One parameter's declaration.

    kind is "float", "int", "bool" or "vector" (one float per spatial dimension).
    rebuild: changing it needs the particles to be rebuilt (the viewer resets).
    log: a slider should move on a log scale (values span decades).
    """

    name: str
    unit: str
    default: Any
    low: float
    high: float
    doc: str
    kind: str = "float"
    symbol: str = ""
    solvers: tuple[str, ...] = (ALL_SOLVERS,)
    rebuild: bool = False
    log: bool = False
    group: str = "physics"

    def applies_to(self, solver: str) -> bool:
        return ALL_SOLVERS in self.solvers or solver in self.solvers

    def default_for(self, dim: int, solver: str | None = None) -> Any:
        """The default in ``dim`` dimensions for ``solver`` (None or unknown: the declared default)."""
        value = _defaults_of(solver).get(self.name, self.default)
        if self.kind == "vector":
            d = tuple(float(c) for c in value)
            # Declared in 3D (y up); 2D drops z.
            return d[:dim]
        return value

    def solver_defaults(self) -> list[tuple[str, Any]]:
        """(solver, default) for every solver whose default differs from the declared one."""
        own = {s: _defaults_of(s).get(self.name, self.default) for s in _SOLVER_DEFAULTS}
        return [(s, value) for s, value in own.items() if value != self.default]

    def validate(self, value: Any, dim: int) -> Any:
        """Return the value converted to its canonical type, or raise ParameterError."""
        if self.kind == "bool":
            if isinstance(value, bool):
                return value
            raise ParameterError(self.name, f"expected true or false, got {value!r}")
        if self.kind == "vector":
            if isinstance(value, (int, float)) and not isinstance(value, bool):
                raise ParameterError(self.name, f"expected a list of {dim} numbers, got {value!r}")
            try:
                comps = [float(c) for c in value]
            except (TypeError, ValueError):
                raise ParameterError(self.name, f"expected a list of {dim} numbers, got {value!r}") from None
            if len(comps) != dim:
                raise ParameterError(self.name, f"expected {dim} components for a {dim}D scene, got {len(comps)}")
            for c in comps:
                self._check_range(c)
            return tuple(comps)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ParameterError(self.name, f"expected a number, got {value!r}")
        if self.kind == "int":
            if not math.isfinite(value) or float(value) != int(value):
                raise ParameterError(self.name, f"expected a whole number, got {value!r}")
            value = int(value)
        else:
            value = float(value)
        self._check_range(value)
        return value

    def _check_range(self, value: float) -> None:
        if not math.isfinite(value):
            raise ParameterError(self.name, f"value {value} is not finite")
        if not (self.low <= value <= self.high):
            raise ParameterError(
                self.name, f"value {value:g} is outside the valid range [{self.low:g}, {self.high:g}] {self.unit}".rstrip()
            )

    def parse(self, text: str, dim: int) -> Any:
        """Parse a ``--set`` value: numbers, true/false, or comma-separated vectors."""
        text = text.strip()
        if self.kind == "bool":
            low = text.lower()
            if low in ("true", "1", "yes", "on"):
                return True
            if low in ("false", "0", "no", "off"):
                return False
            raise ParameterError(self.name, f"expected true or false, got {text!r}")
        if self.kind == "vector":
            parts = [p for p in text.strip("[]() ").split(",") if p.strip()]
            try:
                return self.validate([float(p) for p in parts], dim)
            except ValueError as exc:
                if isinstance(exc, ParameterError):
                    raise
                raise ParameterError(self.name, f"expected {dim} comma-separated numbers, got {text!r}") from None
        try:
            num = float(text)
        except ValueError:
            raise ParameterError(self.name, f"expected a number, got {text!r}") from None
        if self.kind == "int" and math.isfinite(num) and num == int(num):
            num = int(num)
        return self.validate(num, dim)


_P = Param

#: The core declarations (every solver). Solver modules add their own with :func:`declare`.
#: Order is the order of the docs table and the viewer panel.
CORE_PARAMETERS: tuple[Param, ...] = (
    # --- time and resolution ---
    _P("time_step", "s", 2e-3, 1e-7, 1e-2,
       "Time step dt: fixed for muller2003; the upper bound of the adaptive (CFL) step for the others.",
       symbol="dt", log=True, group="time"),
    _P("particle_spacing", "m", 0.01, 1e-4, 1.0, "Initial distance between neighbouring particles; sets the particle count.",
       symbol="dx", rebuild=True, log=True, group="resolution"),
    _P("smoothing_ratio", "1", 2.0, 1.0, 4.0, "Support radius h as a multiple of the particle spacing (h = ratio * dx).",
       symbol="h/dx", rebuild=True, group="resolution"),
    # --- fluid ---
    _P("rest_density", "kg/m^3", 1000.0, 1.0, 1e5, "Rest density rho0 of the equation of state p = k (rho - rho0).",
       symbol="rho0", log=True, group="fluid"),
    _P("pressure_constant", "m^2/s^2", 500.0, 0.0, 1e8,
       "Stiffness k of p = k (rho - rho0); the sound speed is sqrt(k). Larger is stiffer and needs a smaller dt.",
       symbol="k", solvers=("muller2003",), log=True, group="fluid"),
    _P("negative_pressure_factor", "1", 1.0, 0.0, 1.0,
       "Scales negative pressures (rho < rho0): 1 is the thesis' p = k (rho - rho0); 0 clamps p >= 0, "
       "removing the suction on free-surface particles.", symbol="", solvers=("muller2003",), group="fluid"),
    _P("viscosity", "Pa s", 1e-3, 0.0, 1e4,
       "Dynamic viscosity mu: Mueller et al. 2003 eq. (14) in muller2003, Morris et al. 1997 in the others "
       "(water: 1e-3).", symbol="mu", log=True, group="fluid"),
    _P("surface_tension", "N/m", 0.0728, 0.0, 1e3,
       "Surface tension sigma: the colour-field force of Mueller et al. 2003 eq. (19) in muller2003, "
       "Akinci et al. 2013 cohesion and curvature (or CSF) in the others (water: 0.0728).",
       symbol="sigma", log=True, group="fluid"),
    _P("surface_threshold", "1", 0.5, 0.0, 10.0,
       "Surface tension acts where |grad c| > threshold / h (Mueller et al. 2003 sec. 4.4: l), dimensionless.",
       symbol="l*h", group="fluid"),
    # --- body forces ---
    _P("gravity", "m/s^2", (0.0, -9.81, 0.0), -1000.0, 1000.0, "Gravitational acceleration g (y is up).",
       kind="vector", symbol="g", group="forces"),
    # --- boundaries ---
    _P("restitution", "1", 0.5, 0.0, 1.0,
       "Restitution c_R of wall and obstacle collisions: v <- v - (1 + c_R)(v.n)n; 1 is pure reflection.",
       symbol="c_R", group="boundary"),
    # --- user interaction (viewer mouse, or scripted through the API) ---
    _P("interaction_radius", "m", 0.1, 1e-4, 10.0, "Radius of the push/pull force around the cursor.",
       symbol="R", group="interaction"),
    _P("interaction_strength", "m/s^2", 200.0, 0.0, 1e5, "Peak acceleration of the push/pull force at the cursor.",
       symbol="A", log=True, group="interaction"),
    # --- numerics ---
    _P("guard_cfl", "1", 1.0, 0.05, 10.0,
       "Stability guard: stop when a particle would move more than guard_cfl * h in one step.",
       group="numerics"),
    _P("reorder_interval", "steps", 25, 0, 100000,
       "Sort particles by grid cell every N steps for cache locality (0: never).", kind="int", group="numerics"),
)

_BY_NAME: dict[str, Param] = {p.name: p for p in CORE_PARAMETERS}


def declare(*decls: Param) -> None:
    """Add a solver's own parameters (called once, at import of the solver module)."""
    for p in decls:
        old = _BY_NAME.get(p.name)
        if old is not None and old != p:
            raise ValueError(f"parameter {p.name!r} is declared twice, differently")
        _BY_NAME[p.name] = p


#: solver name -> its own defaults, in registration order (the solvers the tables list)
_SOLVER_DEFAULTS: dict[str, dict[str, Any]] = {}
_DEFAULT_SOLVER: list[str] = []


def declare_defaults(solver: str, defaults: dict[str, Any], *, default: bool = False) -> None:
    """Record ``solver``'s own defaults (``Solver.parameter_defaults``; may be empty) when the
    registry registers it; ``default``: it is the solver of a scene that names none."""
    for name in defaults:
        if name not in _BY_NAME:
            raise ValueError(f"solver {solver!r} sets a default for the undeclared parameter {name!r}")
    _SOLVER_DEFAULTS[solver] = dict(defaults)
    if default:
        _DEFAULT_SOLVER[:] = [solver]


def forget_defaults(solver: str) -> None:
    """Drop what :func:`declare_defaults` recorded for ``solver`` (``solvers.unregister``)."""
    _SOLVER_DEFAULTS.pop(solver, None)


def _defaults_of(solver: str | None) -> dict[str, Any]:
    """The solver's own defaults (declared with :func:`declare_defaults`); {} for None or an unknown name."""
    return _SOLVER_DEFAULTS.get(solver, {}) if solver is not None else {}


def default_solver() -> str:
    """The solver a scene or a :class:`Params` gets when none is named."""
    if not _DEFAULT_SOLVER:
        raise RuntimeError("no default solver declared: import sphfluid (its solvers declare it)")
    return _DEFAULT_SOLVER[0]


def all_parameters() -> list[Param]:
    """Every declaration: the core ones, then each solver's, in declaration order."""
    return list(_BY_NAME.values())


def declaration(name: str) -> Param:
    table = _BY_NAME
    try:
        return table[name]
    except KeyError:
        close = [n for n in table if n.startswith(name[:4])]
        hint = f" (did you mean {', '.join(close)}?)" if close else ""
        raise ParameterError(name, f"unknown parameter{hint}; `sphfluid params` lists them") from None


def names(solver: str | None = None) -> list[str]:
    return [p.name for p in all_parameters() if solver is None or p.applies_to(solver)]


def for_solver(solver: str) -> list[Param]:
    """The parameters the named solver reads (the viewer's panel for that solver)."""
    return [p for p in all_parameters() if p.applies_to(solver)]


def reads(solver: str, name: str) -> bool:
    """Whether ``solver`` reads the parameter ``name``, from its declaration (``Param.solvers``).

    For code that sets a parameter only where it has an effect: it asks the declarations, not
    the solver's name. An undeclared name raises ParameterError.
    """
    return declaration(name).applies_to(solver)


class Params:
    """The current values of every parameter for one simulation (``sim.params``).

    Attribute access reads (``params.viscosity``); :meth:`set` validates and writes.
    Values may change between steps (the viewer's sliders do exactly that).
    """

    def __init__(self, dim: int, values: dict[str, Any] | None = None, solver: str | None = None):
        solver = solver or default_solver()
        object.__setattr__(self, "dim", dim)
        object.__setattr__(self, "solver", solver)
        object.__setattr__(self, "_values", {p.name: p.default_for(dim, solver) for p in all_parameters()})
        object.__setattr__(self, "_explicit", set())
        object.__setattr__(self, "version", 0)
        for k, v in (values or {}).items():
            self.set(k, v)

    def set(self, name: str, value: Any) -> None:
        decl = declaration(name)
        self._values[name] = decl.validate(value, self.dim)
        self._explicit.add(name)
        object.__setattr__(self, "version", self.version + 1)

    def explicit(self) -> dict[str, Any]:
        """The values somebody set (scene, ``--set``, API, a slider), as opposed to defaults."""
        return {k: self._values[k] for k in self._explicit}

    def use_solver(self, solver: str) -> None:
        """Switch to ``solver``'s defaults for every value nobody set; set values stay."""
        object.__setattr__(self, "solver", solver)
        for p in all_parameters():
            if p.name not in self._explicit:
                self._values[p.name] = p.default_for(self.dim, solver)
        object.__setattr__(self, "version", self.version + 1)

    def assign(self, other: "Params") -> None:
        """Take every value, and which of them were set, from ``other`` (same dimension)."""
        if other.dim != self.dim:
            raise ValueError(f"cannot assign {other.dim}D parameters to {self.dim}D ones")
        object.__setattr__(self, "solver", other.solver)
        object.__setattr__(self, "_values", dict(other._values))
        object.__setattr__(self, "_explicit", set(other._explicit))
        object.__setattr__(self, "version", self.version + 1)

    def update(self, values: dict[str, Any]) -> None:
        for k, v in values.items():
            self.set(k, v)

    def set_from_text(self, assignment: str) -> None:
        """Apply one ``key=value`` string (the CLI's ``--set``)."""
        if "=" not in assignment:
            raise ParameterError(assignment, "expected key=value")
        key, text = assignment.split("=", 1)
        key = key.strip()
        self._values[key] = declaration(key).parse(text, self.dim)
        self._explicit.add(key)
        object.__setattr__(self, "version", self.version + 1)

    def __getattr__(self, name: str) -> Any:
        try:
            return self._values[name]
        except KeyError:
            raise AttributeError(name) from None

    def __setattr__(self, name: str, value: Any) -> None:
        self.set(name, value)

    def __getitem__(self, name: str) -> Any:
        declaration(name)
        return self._values[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._values)

    def as_dict(self) -> dict[str, Any]:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in self._values.items()}

    def copy(self) -> "Params":
        new = Params(self.dim, solver=self.solver)
        new.assign(self)
        object.__setattr__(new, "version", 0)
        return new

    @property
    def support_radius(self) -> float:
        return self.smoothing_ratio * self.particle_spacing


def table_rows(solver: str | None = None) -> Iterable[tuple[str, str, str, str, str, str]]:
    """(name, symbol, unit, default, range, doc) for the docs table and ``sphfluid params``."""
    for p in all_parameters():
        if solver is not None and not p.applies_to(solver):
            continue
        if solver is not None:
            default = _show(p, p.default_for(3, solver))
        else:
            default = _show(p, p.default)
            others: dict[str, list[str]] = {}
            for s, value in p.solver_defaults():
                others.setdefault(_show(p, value), []).append(s)
            if others:
                default += "".join(f" ({v} for {', '.join(ss)})" for v, ss in others.items())
        rng = f"[{p.low:g}, {p.high:g}]"
        yield p.name, p.symbol, p.unit, default, rng, p.doc


def _show(p: Param, value: Any) -> str:
    if p.kind == "vector":
        return ", ".join(f"{c:g}" for c in value)
    return str(value).lower() if p.kind == "bool" else f"{value:g}"


def markdown_table(solver: str | None = None) -> str:
    lines = ["| name | symbol | unit | default | range | meaning |", "|---|---|---|---|---|---|"]
    for row in table_rows(solver):
        cells = [f"`{row[0]}`"] + [c.replace("|", "\\|") for c in row[1:]]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)
