"""Units of the particle fields and diagnostics, per dimension.

A 2D simulation is a slice of unit depth through a fluid that does not vary along the
third axis: its densities (kg/m^3), pressures (Pa), positions and speeds are the 3D ones,
but an *extensive* quantity (one summed over particles: a particle's mass, the kinetic
energy, the momentum) is per metre of that depth. The labels say so, so that 2D masses are
not read as kilograms.

    units.field_units(2)["mass"]        # 'kg/m (per metre of depth)'
    units.diagnostic_units(3)["kinetic_energy"]   # 'J'
"""

from __future__ import annotations

PER_DEPTH = " (per metre of depth)"

#: per-particle fields of State: (3D unit, 2D unit); extensive ones differ
_FIELDS = {
    "x": ("m", "m"),
    "v": ("m/s", "m/s"),
    "a": ("m/s^2", "m/s^2"),
    "rho": ("kg/m^3", "kg/m^3"),
    "p": ("Pa", "Pa"),
    "mass": ("kg", "kg/m" + PER_DEPTH),
    "id": ("1", "1"),
    "speed": ("m/s", "m/s"),
}

#: Simulation.diagnostics() entries
_DIAGNOSTICS = {
    "time": ("s", "s"),
    "step": ("1", "1"),
    "particles": ("1", "1"),
    "kinetic_energy": ("J", "J/m" + PER_DEPTH),
    "max_speed": ("m/s", "m/s"),
    "mass": ("kg", "kg/m" + PER_DEPTH),
    "density_error_max": ("1", "1"),
    "density_error_avg": ("1", "1"),
    "mean_density": ("kg/m^3", "kg/m^3"),
    "solver_iterations": ("1", "1"),
}


def _pick(table: dict, dim: int) -> dict[str, str]:
    if dim not in (2, 3):
        raise ValueError(f"dim must be 2 or 3, got {dim!r}")
    return {k: v[0 if dim == 3 else 1] for k, v in table.items()}


def field_units(dim: int) -> dict[str, str]:
    """Unit of every core particle field (and the derived ``speed``) in ``dim`` dimensions."""
    return _pick(_FIELDS, dim)


def diagnostic_units(dim: int) -> dict[str, str]:
    """Unit of every entry of ``Simulation.diagnostics()`` (summary.json's ``diagnostics``)."""
    return _pick(_DIAGNOSTICS, dim)


def units_for(names, dim: int) -> dict[str, str]:
    """Units of the given field names; a solver's own field without a known unit is left out."""
    known = field_units(dim)
    return {n: known[n] for n in names if n in known}
