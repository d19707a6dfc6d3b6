"""A dam break with a pressure probe on the far wall, and the run read back with load_run.

    python examples/dam_break_probe.py [--out DIR]

Runs the library's 2D dam break (a 0.4 m x 0.8 m water column in a 1.6 m tank, DFSPH) for
1 s at a 1 cm spacing (3200 particles, a few seconds on two cores), writing a
run folder. The pressure 5 cm above the floor on the right wall is sampled at every frame
time: the surge reaches the wall at about 0.4 s, and the impact shows as the peak of the
time series. The plot goes to DIR/dam_break_probe.png, the series to DIR/probe.csv.

The pressure is sampled here with a few lines of NumPy (a kernel-weighted average of the
particle pressures around the point); sphfluid's own probes (``Simulation.probe``) do the
same inside the run loop where available.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import sphfluid
from sphfluid.io.run import run_headless

PROBE = np.array([1.58, 0.05])  # m: on the right wall (x = 1.6 m), 5 cm above the floor


def sample_pressure(x: np.ndarray, p: np.ndarray, point: np.ndarray, h: float) -> float:
    """Kernel-weighted (Shepard) average of the particle pressures within h of ``point`` (Pa);
    NaN where no particle is that close (the fluid has not arrived)."""
    r2 = np.sum((x - point) ** 2, axis=1)
    w = np.clip(1.0 - r2 / (h * h), 0.0, None) ** 3  # poly6 shape: weights need no normalisation here
    return float(np.sum(w * p) / np.sum(w)) if np.any(w > 0) else float("nan")


def main(argv=None) -> Path:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="example-output", help="folder for the run and the plot")
    ap.add_argument("--time", type=float, default=1.0, help="simulated seconds (default 1)")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    run_dir = out / "dam-break-probe"
    if run_dir.exists():
        import shutil

        shutil.rmtree(run_dir)

    sim = sphfluid.Simulation.from_scene("dam-break", dim=2, particle_spacing=0.01)
    result = run_headless(sim, run_dir, end_time=args.time, frame_rate=50.0)
    print(f"{result.status}: {result.steps} steps, {result.frames} frames in {result.wall_time:.1f} s -> {run_dir}")

    run = sphfluid.load_run(run_dir)
    h = run.scene.parameters.get("support_radius") or 2.0 * run.scene.parameters["particle_spacing"]
    times, pressure = [], []
    for frame in run.frames:  # read one file at a time
        times.append(frame.time)
        pressure.append(sample_pressure(frame.positions, frame.pressure, PROBE, h))
    times, pressure = np.array(times), np.array(pressure)
    np.savetxt(out / "probe.csv", np.column_stack([times, pressure]), delimiter=",",
               header="time_s,probe_pressure_Pa", comments="")
    hit = times[np.nanargmax(pressure)] if np.any(np.isfinite(pressure)) else float("nan")
    print(f"probe at x = {PROBE[0]} m, y = {PROBE[1]} m: peak {np.nanmax(pressure):.0f} Pa at t = {hit:.2f} s "
          f"(units: {run.frames[0].units['p']})")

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
