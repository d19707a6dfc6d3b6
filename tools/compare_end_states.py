"""End states of every built-in scene x dimension x solver after a fixed number of steps.

A refactor that should not change behaviour proves it with two runs of this script, one on
the old code and one on the new, and a comparison:

    SPHFLUID_THREADS=2 python tools/compare_end_states.py before.npz       # on the old commit
    SPHFLUID_THREADS=2 python tools/compare_end_states.py after.npz        # on the new one
    python tools/compare_end_states.py --compare before.npz after.npz

Each case (``dam-break-2d-dfsph``, ...) stores x, v, rho, p (in particle-id order, so that a
change of the internal particle order alone does not count as a difference), time and step.
The comparison reports per case whether every array is bitwise equal, else the largest
absolute difference per field; it exits with 1 if any case differs or is missing.

Every scene runs at its own particle spacing (2D: 900-6400 particles, 3D: 1700-16000) for
200 steps (8 particle reorders; 0.04 s of muller2003's fixed step, up to 0.4 s of the
pressure solvers' adaptive one): about a minute on two cores in all. ``--spacing-3d``
coarsens the 3D cases and ``--steps`` shortens them. A run that becomes unstable is recorded as such (its last
good state is stored), so the comparison still says whether it failed the same way.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

FIELDS = ("x", "v", "rho", "p")
SEP = "::"  # case SEP field, the .npz keys


def cases(scenes=None, dims=(2, 3), solvers=None):
    import sphfluid  # noqa: PLC0415  (keeps --compare free of the Numba import)

    for name in scenes or sphfluid.scenes.names():
        for dim in dims:
            for solver in solvers or sphfluid.solvers.names():
                yield name, dim, solver


def run_case(name: str, dim: int, solver: str, steps: int, spacing_3d: float) -> dict[str, np.ndarray]:
    import sphfluid  # noqa: PLC0415

    scene = sphfluid.scenes.load(name, dim)
    spacing = float(scene.parameters.get("particle_spacing", sphfluid.Params(dim).particle_spacing))
    if dim == 3:
        spacing = max(spacing, spacing_3d)
    sim = sphfluid.Simulation.from_scene(scene, solver=solver, particle_spacing=spacing)
    status = "ok"
    try:
        sim.run(steps=steps)
    except sphfluid.UnstableSimulation as exc:
        status = f"unstable: {str(exc).splitlines()[0]}"
    state = sim.state.by_id()
    out = {f: np.ascontiguousarray(getattr(state, f)) for f in FIELDS}
    out["time"] = np.float64(sim.time)
    out["step"] = np.int64(sim.step_count)
    out["n"] = np.int64(state.n)
    out["particle_spacing"] = np.float64(spacing)
    out["status"] = np.array(status)
    return out


def write(path: Path, steps: int, spacing_3d: float, scenes, dims, solvers) -> None:
    arrays: dict[str, np.ndarray] = {"steps": np.int64(steps)}
    t_all = time.perf_counter()
    for name, dim, solver in cases(scenes, dims, solvers):
        case = f"{name}-{dim}d-{solver}"
        t0 = time.perf_counter()
        res = run_case(name, dim, solver, steps, spacing_3d)
        for k, v in res.items():
            arrays[f"{case}{SEP}{k}"] = v
        print(f"{case:34s} n={int(res['n']):6d} step={int(res['step']):4d} t={float(res['time']):.6f} s "
              f"{str(res['status'])[:60]:s} ({time.perf_counter() - t0:.1f} s)", flush=True)
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, **arrays)
    print(f"wrote {path} ({time.perf_counter() - t_all:.0f} s in all)")


def _by_case(z) -> dict[str, dict[str, np.ndarray]]:
    out: dict[str, dict[str, np.ndarray]] = {}
    for key in z.files:
        if SEP in key:
            case, field = key.split(SEP, 1)
            out.setdefault(case, {})[field] = z[key]
    return out


def compare(a_path: Path, b_path: Path) -> int:
    with np.load(a_path) as za, np.load(b_path) as zb:
        a, b = _by_case(za), _by_case(zb)
    differ = 0
    for case in sorted(set(a) | set(b)):
        if case not in a or case not in b:
            print(f"{case:34s} only in {a_path if case in a else b_path}")
            differ += 1
            continue
        notes = []
        for field in sorted(set(a[case]) | set(b[case])):
            x, y = a[case].get(field), b[case].get(field)
            if x is None or y is None:
                notes.append(f"{field}: missing on one side")
            elif x.dtype != y.dtype or x.shape != y.shape:
                notes.append(f"{field}: {x.dtype}{x.shape} vs {y.dtype}{y.shape}")
            elif x.tobytes() != y.tobytes():
                if x.dtype.kind in "fi":
                    diff = np.abs(x.astype(np.float64) - y.astype(np.float64))
                    notes.append(f"{field}: max |diff| {np.nanmax(diff) if diff.size else 0.0:.3g}"
                                 + (" (nan on one side)" if np.isnan(diff).any() else ""))
                else:
                    notes.append(f"{field}: {x} vs {y}")
        if notes:
            differ += 1
            print(f"{case:34s} DIFFERS  " + "; ".join(notes))
        else:
            print(f"{case:34s} bitwise equal")
    total = len(set(a) | set(b))
    print(f"{total - differ} of {total} cases bitwise equal")
    return 1 if differ else 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("output", nargs="?", type=Path, help="the .npz to write the end states to")
    ap.add_argument("--compare", nargs=2, type=Path, metavar=("A.npz", "B.npz"), help="compare two outputs")
    ap.add_argument("--steps", type=int, default=200, help="steps per case (default 200)")
    ap.add_argument("--spacing-3d", type=float, default=0.0,
                    help="run the 3D cases at least this coarse (m; default: the scenes' own spacing)")
    ap.add_argument("--scene", action="append", help="only this scene (repeatable)")
    ap.add_argument("--solver", action="append", help="only this solver (repeatable)")
    ap.add_argument("--dim", type=int, action="append", choices=(2, 3), help="only this dimension (repeatable)")
    args = ap.parse_args(argv)
    if args.compare:
        return compare(*args.compare)
    if args.output is None:
        ap.error("give an output .npz, or --compare A.npz B.npz")
    write(args.output, args.steps, args.spacing_3d, args.scene, tuple(args.dim or (2, 3)), args.solver)
    return 0


if __name__ == "__main__":
    sys.exit(main())
