"""A dam break with a pressure probe on the far wall, and the run read back with load_run
======================================================================================


    python examples/dam_break_probe.py [--out DIR]

Runs the library's 2D dam break (a 0.4 m x 0.8 m water column in a 1.6 m tank, DFSPH) for
1 s at a 1 cm spacing (3200 particles, a few seconds on two cores), writing a
run folder. The pressure 5 cm above the floor on the right wall is sampled at every step:
the surge reaches the wall at about 0.4 s, and the impact shows as the peak of the
time series. The plot goes to DIR/dam_break_probe.png, the series to DIR/probe.csv.

The probe is a ``[[probe]]`` entry added to the scene, so ``sphfluid run`` samples it at
every step into the run folder's probes.csv, which ``load_run`` reads back; the same value is
available at any moment from ``Simulation.probe(points, "pressure")``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import sphfluid
from sphfluid.io.run import run_headless

PROBE = np.array([1.6, 0.05])  # m: on the right wall (x = 1.6 m), 5 cm above the floor


def main(argv=None) -> Path:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="example-output", help="folder for the run and the plot")
    ap.add_argument("--time", type=float, default=1.0, help="simulated seconds (default 1)")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    run_dir = out / "dam-break-probe"
    if run_dir.exists():
        import shutil

        shutil.rmtree(run_dir)

    table = sphfluid.scenes.load("dam-break", 2).to_dict()
    table["probe"] = [{"name": "wall", "point": PROBE.tolist(), "quantity": "pressure"}]
    scene = sphfluid.scenes.from_dict(table, source="dam_break_probe.py")  # validated like a scene file
    sim = sphfluid.Simulation.from_scene(scene, particle_spacing=0.01)
    result = run_headless(sim, run_dir, end_time=args.time, frame_rate=50.0)
    print(f"{result.status}: {result.steps} steps, {result.frames} frames in {result.wall_time:.1f} s -> {run_dir}")

    run = sphfluid.load_run(run_dir)
    times, pressure = run.probes["time_s"], run.probes["wall_pressure_Pa"]  # every step, raw
    np.savetxt(out / "probe.csv", np.column_stack([times, pressure]), delimiter=",",
               header="time_s,probe_pressure_Pa", comments="")
    hit = times[np.nanargmax(pressure)] if np.any(np.isfinite(pressure)) else float("nan")
    print(f"probe at x = {PROBE[0]} m, y = {PROBE[1]} m: peak {np.nanmax(pressure):.0f} Pa at t = {hit:.2f} s "
          f"({len(times)} samples; the last frame's pressure is in {run.frames[-1].units['p']})")
    print(f"the same point now, from the simulation: {sim.probe(PROBE, 'pressure')[0]:.0f} Pa")

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.2), dpi=100)
    ax.plot(times, pressure, lw=1.5)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("pressure (Pa)")
    ax.set_title("dam break: pressure 5 cm up the far wall")
    fig.tight_layout()
    png = out / "dam_break_probe.png"
    fig.savefig(png)
    plt.close(fig)
    print(f"plot: {png}")
    return png


if __name__ == "__main__":
    main()
