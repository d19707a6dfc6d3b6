"""muller2003: the thesis' fluid, Mueller, Charypar & Gross 2003 [MCG03].

M. Mueller, D. Charypar, M. Gross. Particle-Based Fluid Simulation for Interactive
Applications. Proc. ACM SIGGRAPH/Eurographics Symposium on Computer Animation, 2003.

One step (:meth:`Muller2003.step`):

1. neighbours: the cached grid lists, built by :meth:`update_neighbors` right before the step;
2. density by poly6 summation and pressure p = k (rho - rho0)   [MCG03 eqs. (3), (12)],
   summed during the neighbour search itself (one pass over the candidates)
   (negative pressures scaled by negative_pressure_factor, 1 by default: the thesis' law);
3. accelerations: symmetric spiky pressure, viscosity-kernel viscosity, colour-field
   surface tension, gravity, push/pull                          [MCG03 eqs. (10), (14), (19)];
4. symplectic Euler v += dt a, x += dt v, then collisions with walls and obstacles
   reflecting v about the surface normal with restitution c_R (physics/collide.py);
5. stability guard; the new x, v, a, rho, p are committed only if it passes.

(The thesis printed the position update with a typo; step 4 is the symplectic Euler
update it meant: the position uses the *new* velocity.)
"""

from __future__ import annotations

import math

import numpy as np

from ..kernels.mcg03 import KernelCoefficients
from ..physics.density import density_poly6_linear_eos, lists_and_density_poly6
from ..physics.forces import muller_step
from .base import Solver, StepStats, gravity3, guard_check


class Muller2003(Solver):
    name = "muller2003"
    citation = "Mueller, Charypar & Gross 2003, Particle-Based Fluid Simulation for Interactive Applications"
    # The thesis' fluid is not water: its linear EOS p = k (rho - rho0), k = 500 m^2/s^2 by default,
    # is stable at a fixed 0.2 ms step and with a viscosity of 10 Pa s (this solver's defaults since
    # the first release); the others default to water's 1e-3 Pa s and a 2 ms bound (params.py)
    parameter_defaults = {"time_step": 2e-4, "viscosity": 10.0}

    def __init__(self, geometry, dim: int):
        super().__init__(geometry, dim)
        self._coef = None
        self._fused = None  # (grid, generation, rho, p, emax, eavg) of the last fused search

    def _coefficients(self, h: float) -> KernelCoefficients:
        if self._coef is None or self._coef.h != h:
            self._coef = KernelCoefficients.for_dim(self.dim, h)
        return self._coef

    def compute_density(self, state, neighbors, params, rho=None, p=None) -> None:
        """Step 2 alone, into ``rho``/``p`` (default: the state's arrays); returns (max, mean) compression."""
        h = params.support_radius
        c = self._coefficients(h)
        return density_poly6_linear_eos(state.x, state.mass, neighbors.nbr, neighbors.nbr_count, h, c.poly6,
                                 params.pressure_constant, params.rest_density,
                                 state.rho if rho is None else rho, state.p if p is None else p,
                                 params.negative_pressure_factor)

    def update_neighbors(self, grid, state, params) -> None:
        """Steps 1-2 in one pass: the neighbour search also sums the density (into scratch)."""
        h = params.support_radius
        c = self._coefficients(h)
        rho, p = self.scratch("rho", state.rho), self.scratch("p", state.p)
        emax, eavg = lists_and_density_poly6(grid, state.x, state.mass, h, c.poly6, params.pressure_constant,
                                             params.rest_density, rho, p, params.negative_pressure_factor)
        self._fused = (grid, grid.generation, rho, p, emax, eavg)

    def _density_for(self, state, neighbors, params):
        """rho, p and compression stats for this step: the fused search's if current, else a pass."""
        f = self._fused
        self._fused = None
        if f is not None and f[0] is neighbors and f[1] == neighbors.generation:
            return f[2:]
        rho, p = self.scratch("rho", state.rho), self.scratch("p", state.p)
        emax, eavg = self.compute_density(state, neighbors, params, rho, p)
        return rho, p, emax, eavg

    def initialize_fields(self, state, grid, params) -> None:
        rho, p, _, _ = self._density_for(state, grid, params)
        state.rho[:] = rho
        state.p[:] = p

    def step(self, state, neighbors, params, dt, forcing):
        h = params.support_radius
        c = self._coefficients(h)
        rho, p, emax, eavg = self._density_for(state, neighbors, params)
        a, x_new, v_new = self.scratch("a", state.a), self.scratch("x", state.x), self.scratch("v", state.v)
        g = self.geometry
        # steps 3-4 in one pass: accelerations, symplectic Euler, collisions
        vmax2, bad = muller_step(state.x, state.v, state.mass, rho, p, neighbors.nbr, neighbors.nbr_count,
                               h, c.poly6, c.spiky, c.visc_lap, params.viscosity, params.surface_tension,
                               params.surface_threshold / h, gravity3(params),
                               forcing.packed(params.interaction_radius, params.interaction_strength), a,
                               dt, g.lower, g.upper, g.planes, g.poly_start, g.spheres, params.restitution,
                               x_new, v_new)
        stats = StepStats(dt=dt, max_speed=math.sqrt(vmax2), density_error_max=emax, density_error_avg=eavg,
                          non_finite=bad)
        guard_check(stats, dt, h, params.guard_cfl)
        self.commit(state, x=x_new, v=v_new, a=a, rho=rho, p=p)
        return stats

    def particle_mass(self, params) -> float:
        """Mass that gives rest density exactly to a particle inside a full lattice.

        With h = 2 dx, the poly6 sum over a square lattice of dx^dim cells is not
        1/dx^dim (about 1-3 % off), so m = rho0 dx^dim would start the fluid
        compressed or expanded and set it in motion. Calibrating the mass to the
        lattice sum makes the initial block sit at p = 0.
        """
        dx, h = params.particle_spacing, params.support_radius
        m = int(math.ceil(h / dx)) + 1
        axis = np.arange(-m, m + 1) * dx
        sites = np.stack(np.meshgrid(*([axis] * self.dim), indexing="ij"), -1).reshape(-1, self.dim)
        r2 = np.einsum("ij,ij->i", sites, sites)
        c = self._coefficients(h)
        wsum = float(np.sum(np.where(r2 < h * h, c.poly6 * (h * h - r2) ** 3, 0.0)))
        return params.rest_density / wsum

    def sound_speed(self, params) -> float:
        # p = k (rho - rho0)  =>  c^2 = dp/drho = k
        return math.sqrt(params.pressure_constant)
