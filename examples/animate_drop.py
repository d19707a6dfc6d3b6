"""What a notebook cell does, as a script: simulate a drop falling into a pool and animate it
==========================================================================================


    python examples/animate_drop.py [--out DIR]

In Jupyter the last line of a cell, ``animate(sim, until=0.6)``, shows the animation inline
(an interactive player); here it is saved as DIR/drop.html, to open in a browser. The run
shows a progress bar in simulated time (``progress=True``; a widget in Jupyter) while it
settles the first 0.1 s, then animates 0.1 s to 0.6 s at 25 pictures per simulated second.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import sphfluid
from sphfluid.notebook import animate


def main(argv=None) -> Path:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="example-output", help="folder for drop.html")
    ap.add_argument("--until", type=float, default=0.6, help="simulated seconds (default 0.6)")
    args = ap.parse_args(argv)
    sim = sphfluid.Simulation.from_scene("drop", dim=2, particle_spacing=0.02)
    sim.run(until=0.1, progress=True)
    anim = animate(sim, until=args.until, frame_rate=25, width=400)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    page = out / "drop.html"
    page.write_text(f"<html><body>{anim.html}</body></html>", encoding="utf-8")
    print(f"{anim!r} -> {page}")
    return page


if __name__ == "__main__":
    main()
