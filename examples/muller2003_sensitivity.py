"""The thesis' sensitivity study, as a small sweep: how muller2003's pressure constant k and rest
==============================================================================================

density rho0 set the spacing a tank of fluid settles to.

    python examples/muller2003_sensitivity.py [--out DIR] [--workers 2]

Nine cases (k = 5, 20, 80 m^2/s^2 x rho0 = 700, 1000, 1400 kg/m^3) of the coarse settling tank
of examples/sweeps/settling-tank.2d.toml, 1 s each, run by sphfluid.sweep on a Dask
LocalCluster (resumable: run it again and the finished cases are skipped). rho0 is changed
after the particles are made (``live``, like the viewer's slider), so the particle masses stay
those of 1000 kg/m^3 and the fluid must pack or spread to reach the new rest density.

What to expect (the muller2003 equation of state p = k (rho - rho0)): a stiffer fluid (larger
k) is compressed less by its own weight, so its particles sit further apart; a larger rho0
packs them closer. The table and DIR/metrics.png show the mean nearest-neighbour spacing and
the largest compression for every case.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from sphfluid import sweep

# this folder (the sphinx-gallery build runs the script from here without setting __file__)
HERE = Path(globals().get("__file__", "muller2003_sensitivity.py")).resolve().parent


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="example-output/muller2003-sensitivity", help="results folder")
    ap.add_argument("--workers", type=int, default=2, help="Dask worker processes (default 2)")
    ap.add_argument("--time", type=float, default=1.0, help="simulated seconds per case (default 1)")
    args = ap.parse_args(argv)
    study = sweep.from_dict({
        "name": "muller2003-sensitivity",
        "scene": "settling-tank.2d.toml",
        "end_time": args.time,
        "metrics": ["mean_spacing", "max_density_error", "stable"],
        "live": ["rest_density"],
        "grid": {"pressure_constant": [5.0, 20.0, 80.0], "rest_density": [700.0, 1000.0, 1400.0]},
    }, source=str(HERE / "muller2003_sensitivity.py"), base_dir=HERE / "sweeps")
    result = sweep.run_sweep(study, workers=args.workers, out=args.out, quiet=True)
    table = result.table
    cols = ["pressure_constant", "rest_density", "mean_spacing", "max_density_error", "stable"]
    print(table[cols].to_string(index=False))
    if result.failed:
        print(f"{len(result.failed)} case(s) failed: {result.failed}")
    print(f"{result.ran} case(s) run, {result.skipped} found finished; results in {result.out}")
    return result


if __name__ == "__main__":
    main()
