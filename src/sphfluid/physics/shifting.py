"""Particle shifting: a post-step pass that keeps the particle distribution uniform.

Incompressible SPH moves particles with the flow only, so where streamlines converge (the
stagnation points of a Taylor-Green vortex) the particles are squeezed into rows, the kernel
sums lose accuracy and the pressure solve works against the arrangement instead of the
flow. Shifting moves every particle a little down its concentration gradient after each
step and corrects its velocity to the new position (Xu, Stansby & Laurence 2009 [XSL09];
the Fickian form of Lind, Xu, Stansby & Rogers 2012 [LXSR12]; the coefficient of Skillen,
Lind, Stansby & Rogers 2013 [SLSR13]):

    C_i       = sum_j V_j W_ij                               concentration (1 on a full lattice)
    grad C_i  = sum_j V_j (1 + R (W_ij / W(dx))^n) grad W_ij  + sum_b V_b grad W_ib
    dr_i      = - D_i grad C_i
    v_i      <- v_i + (dr_i . grad) v_i,   (dr_i . grad) v_i = sum_j V_j (v_j - v_i) (dr_i . grad W_ij)

with rest volumes V_j = m_j / rho0 (as DFSPH's), h the support radius (h/2 is the smoothing
length of the papers' cubic spline), and R = 0.2, n = 4 the anti-clumping term [LXSR12] takes
from Monaghan's tensile-instability correction (``tensile_r``, ``tensile_n``; R = 0 gives the
plain Fickian shift). The velocity correction is the first-order Taylor expansion [LXSR12]:
the particle moves through the velocity field, not with it.

The coefficient D_i (a length squared; one of two choices):

* ``D_i = A (h/2) U_i dt`` [SLSR13], A = 2 (``coefficient``), U_i the particle's speed or one
  reference speed for all (``speed``; [XSL09] scale with the largest speed of the flow, which
  keeps shifting at stagnation points where the local speed vanishes). A diffusion of the
  positions with coefficient A (h/2) U per unit time, whatever the step size.
* ``D = diffusion_number (h/2)^2`` per pass: a fixed fraction of the explicit diffusion limit,
  for solvers whose step is limited by something else (DFSPH's viscous limit). Measured on a
  lattice perturbed by +-0.1 dx (cubic spline, h = 2 dx, anti-clumping term on): 10 passes of
  0.05 and 0.1 cut the spread of C four- and six-fold; 0.25 does so too but lets it grow back
  (a third of the start after 50 passes); 0.5 makes it grow, nearly every shift capped.
  ``shift_particles(..., iterations=k)`` repeats the pass k times after a step.

The boundary term uses the solver's per-particle sum over Akinci boundary particles
(``boundary_gradient``: ``Solver.boundary_gradient``, from the step's density pass), so particles next to walls are not pulled
into them (a tank filled at rest: largest shift 0.01 dx per pass with it, 0.07 dx without). Free surfaces are not treated (the tangential shift of Lind et
al. is not implemented): there grad C does not vanish and the pass would spread the surface.
Meant for periodic and confined flows.

A shift is capped at ``max_shift`` particle spacings (the pass counts how often). On a
perfect lattice grad C = 0 and the pass does nothing; with one D for all particles the pairs
cancel and the centre of mass stays where it is. Minimum-image displacements on the solver's
periodic axes (``period``), and shifted particles are wrapped back into the box there.

This module takes arrays; ``sphfluid.simulation.shift_particles(sim)`` runs the pass on a
Simulation (its solver's kernel, periods and wall sums): ``stats = shift_particles(sim)``
after every ``sim.step()``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np

from .. import parallel
from .kernels_cubic import kernel_f, kernel_w
from .sph_passes import wrap

SHIFT_COEFFICIENT = 2.0  # A of [SLSR13], the value commonly used with their coefficient
TENSILE_R = 0.2  # R and n of the anti-clumping term [LXSR12]
TENSILE_N = 4
MAX_SHIFT = 0.2  # largest shift in particle spacings per step (a safeguard; counted when it acts)


@dataclass
class ShiftStats:
    """What shifting did: the largest |dr| of a pass and the mean |dr| summed over the passes, in
    particle spacings; how many shifts the cap shortened; the largest |grad C| times the support
    radius before the first pass (0 on a perfect lattice)."""

    max_shift: float
    mean_shift: float
    capped: int
    max_gradient: float


@nb.njit(nogil=True, fastmath=True, cache=True)
def _shift_range(x, v, mass, nbr, nbr_count, period, h, kind, kw, inv_rho0, w_dx, tensile_r, tensile_n, coeff,
                 speed, dt, gb, use_gb, max_dr, dr, dv, start, stop):
    """dr_i and the velocity correction dv_i (module doc); reads x, v only, writes particle i only.

    Returns (sum |dr|, max |dr|, capped count, max |grad C|)."""
    dim = x.shape[1]
    p0 = period[0]
    p1 = period[1]
    p2 = period[2]
    inv_wdx = 1.0 / w_dx
    total = 0.0
    worst = 0.0
    capped = 0
    gmax = 0.0
    for i in range(start, stop):
        xi0 = x[i, 0]
        xi1 = x[i, 1]
        xi2 = x[i, 2] if dim == 3 else 0.0
        g0 = 0.0
        g1 = 0.0
        g2 = 0.0
        for t in range(nbr_count[i]):
            j = nbr[i, t]
            d0 = wrap(xi0 - x[j, 0], p0)
            d1 = wrap(xi1 - x[j, 1], p1)
            r2 = d0 * d0 + d1 * d1
            d2 = 0.0
            if dim == 3:
                d2 = wrap(xi2 - x[j, 2], p2)
                r2 += d2 * d2
            r = math.sqrt(r2)
            vj = mass[j] * inv_rho0
            # (1 + R (W_ij / W(dx))^n) V_j grad W_ij
            f = vj * kernel_f(r, h, kind, kw) * (1.0 + tensile_r * (kernel_w(r, h, kind, kw) * inv_wdx) ** tensile_n)
            g0 += f * d0
            g1 += f * d1
            g2 += f * d2
        if use_gb:
            g0 += gb[i, 0]
            g1 += gb[i, 1]
            if dim == 3:
                g2 += gb[i, 2]
        gn = math.sqrt(g0 * g0 + g1 * g1 + g2 * g2)
        gmax = max(gmax, gn)
        u = speed
        if u < 0.0:  # local speed [SLSR13]
            u = v[i, 0] * v[i, 0] + v[i, 1] * v[i, 1]
            if dim == 3:
                u += v[i, 2] * v[i, 2]
            u = math.sqrt(u)
        D = coeff * u * dt
        s0 = -D * g0
        s1 = -D * g1
        s2 = -D * g2
        sn = D * gn
        if sn > max_dr:
            c = max_dr / sn
            s0 *= c
            s1 *= c
            s2 *= c
            sn = max_dr
            capped += 1
        total += sn
        worst = max(worst, sn)
        dr[i, 0] = s0
        dr[i, 1] = s1
        if dim == 3:
            dr[i, 2] = s2
        # (dr_i . grad) v_i = sum_j V_j (v_j - v_i) (dr_i . grad W_ij)
        c0 = 0.0
        c1 = 0.0
        c2 = 0.0
        if sn > 0.0:
            for t in range(nbr_count[i]):
                j = nbr[i, t]
                d0 = wrap(xi0 - x[j, 0], p0)
                d1 = wrap(xi1 - x[j, 1], p1)
                r2 = d0 * d0 + d1 * d1
                d2 = 0.0
                if dim == 3:
                    d2 = wrap(xi2 - x[j, 2], p2)
                    r2 += d2 * d2
                proj = mass[j] * inv_rho0 * kernel_f(math.sqrt(r2), h, kind, kw) * (s0 * d0 + s1 * d1 + s2 * d2)
                c0 += (v[j, 0] - v[i, 0]) * proj
                c1 += (v[j, 1] - v[i, 1]) * proj
                if dim == 3:
                    c2 += (v[j, 2] - v[i, 2]) * proj
        dv[i, 0] = c0
        dv[i, 1] = c1
        if dim == 3:
            dv[i, 2] = c2
    return total, worst, capped, gmax


@nb.njit(nogil=True, fastmath=True, cache=True)
def _apply_range(x, v, dr, dv, period, lower, correct_velocity, start, stop):
    """x += dr (wrapped into the box on periodic axes), v += dv."""
    dim = x.shape[1]
    for i in range(start, stop):
        for d in range(dim):
            xd = x[i, d] + dr[i, d]
            if period[d] > 0.0:
                xd -= period[d] * math.floor((xd - lower[d]) / period[d])
            x[i, d] = xd
            if correct_velocity:
                v[i, d] += dv[i, d]


def shift_pass(x, v, mass, nbr, nbr_count, period, lower, kern, rest_density, spacing, dt, *,
               coefficient=SHIFT_COEFFICIENT, speed=None, diffusion_number=None, boundary_gradient=None,
               max_shift=MAX_SHIFT, correct_velocity=True, tensile_r=TENSILE_R, tensile_n=TENSILE_N) -> ShiftStats:
    """One pass: shift x (and correct v) in place; the arrays of a State and a neighbour table of
    real indices (module doc for the options).

    ``kern``: a SplineKernel (physics/kernels_cubic.py); ``period``: (3,) per-axis periods (0: none);
    ``lower``: the box's lower corner (periodic wrap); ``spacing``: the particle spacing dx;
    ``speed``: None for each particle's own speed, else one speed (m/s) for all;
    ``diffusion_number``: if given, D = diffusion_number (h/2)^2 (``coefficient``, ``speed``
    and ``dt`` are then unused); ``boundary_gradient``: (n, >= dim) sum_b V_b grad W_ib, or None.
    """
    n, dim = x.shape
    dr = np.zeros((n, dim))
    dv = np.zeros((n, dim))
    use_gb = boundary_gradient is not None
    gb = np.ascontiguousarray(boundary_gradient) if use_gb else np.zeros((1, 3))
    w_dx = float(kern.W(np.array([spacing]))[0])
    u = -1.0 if speed is None else float(speed)
    coeff = coefficient * 0.5 * kern.h
    if diffusion_number is not None:  # D = diffusion_number (h/2)^2: coeff * u * dt with u = 1, dt = 1
        coeff, u, dt = diffusion_number * (0.5 * kern.h) ** 2, 1.0, 1.0
    parts = parallel.run(_shift_range, n, x, v, mass, nbr, nbr_count, np.asarray(period, dtype=np.float64), kern.h,
                         kern.kind, kern.w_norm, 1.0 / rest_density, w_dx, float(tensile_r), int(tensile_n),
                         coeff, u, float(dt), gb, use_gb, max_shift * spacing, dr, dv)
    parallel.run(_apply_range, n, x, v, dr, dv, np.asarray(period, dtype=np.float64),
                 np.asarray(lower, dtype=np.float64), bool(correct_velocity))
    total = sum(p[0] for p in parts)
    return ShiftStats(max_shift=max(p[1] for p in parts) / spacing, mean_shift=total / max(n, 1) / spacing,
                      capped=int(sum(p[2] for p in parts)), max_gradient=max(p[3] for p in parts) * kern.h)
