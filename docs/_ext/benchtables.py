"""Sphinx extension: the benchmark JSON files (``sphfluid bench --json``) as tables.

A page that contains the line ``<!-- benchmarks:tables -->`` gets, in its place, one
section per ``benchmarks/*.json`` file: the machine it was measured on, then the
throughput, linear-cost, start-up and neighbour-search tables of ``sphfluid.bench.throughput``. The
tables are made when the page is read, so a new or regenerated JSON file shows up at
the next build without editing any page.
"""

from __future__ import annotations

import json
from pathlib import Path

MARKER = "<!-- benchmarks:tables -->"
ROOT = Path(__file__).resolve().parents[2]
BENCH_DIR = ROOT / "benchmarks"


def _table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def _verdict(passed) -> str:
    return "pass" if passed else "FAIL"


def machine_line(m: dict) -> str:
    """One sentence naming the machine and the software of a results file."""
    cpu = m.get("cpu_model") or f"{m.get('processor', '?')} (CPU model not recorded)"
    parts = [f"{cpu}, {m.get('cpus', '?')} cores, {m.get('numba_threads', '?')} Numba threads",
             f"Python {m.get('python', '?')}, NumPy {m.get('numpy', '?')}, Numba {m.get('numba', '?')}",
             f"sphfluid {m.get('sphfluid', '?')}"]
    load = m.get("load_average")
    if load:
        parts.append(f"load average {load[0]:.1f} at the start")
    date = str(m.get("date", ""))[:10]
    if date:
        parts.append(f"measured {date}")
    return "; ".join(parts) + "."


def render_results(name: str, d: dict) -> str:
    """Markdown (MyST) for one results file."""
    out = [f"### `{name}`", "", machine_line(d.get("machine", {})), ""]
    if "solver" in d:  # the throughput benchmark's settings (bench --solvers files say theirs below)
        out.append(f"Scene `{d.get('scene', '?')}`, solver `{d['solver']}`, h = "
                   f"{d.get('smoothing_ratio', '?')} dx, {d.get('dtype', '?')}"
                   + (", `--quick` (indicative only)" if d.get("quick") else "") + ".")
        out.append("")
    if d.get("throughput"):
        rows = [[f"{r['dim']}D", f"{r['particles']:,}", f"{r['time_step']:.3g} s",
                 f"{r['particle_steps_per_second']:.3g}", ", ".join(f"{w:.3g}" for w in r.get("windows", [])),
                 f">= {r['target']:.3g}", _verdict(r["passed"])] for r in d["throughput"]]
        out += ["Throughput (particle-steps per second, the median of the timed windows):", "",
                _table(["dim", "particles", "dt", "particle-steps/s", "windows", "target", ""], rows), ""]
    if d.get("linear_cost"):
        rows = [[f"{r['dim']}D", f"{r['small']:,} -> {r['large']:,}", f"{r['particle_ratio']:.2f}",
                 f"{r['step_time_ratio']:.2f}", f"<= {r['target']:.3g}", _verdict(r["passed"])]
                for r in d["linear_cost"]]
        out += ["Linear cost (step time ratio against particle ratio):", "",
                _table(["dim", "particles", "particle ratio", "step-time ratio", "target", ""], rows), ""]
    c = d.get("compile")
    if c:
        rows = []
        if c.get("cold_seconds") is not None:
            rows.append(["first run (cold cache)", f"{c['cold_seconds']:.2f} s", f"<= {c['cold_target']:g} s",
                         _verdict(c["cold_passed"])])
        if c.get("warm_seconds") is not None:
            rows.append(["later start (warm cache)", f"{c['warm_seconds']:.2f} s", f"<= {c['warm_target']:g} s",
                         _verdict(c["warm_passed"])])
        if c.get("compile_seconds") is not None:
            rows.append(["JIT compilation (cold - warm)", f"{c['compile_seconds']:.2f} s", "", ""])
        if rows:
            out += ["Start-up (import, scene, first step; interpreter start excluded):", "",
                    _table(["figure", "time", "target", ""], rows), ""]
    if d.get("solvers") and "ratio" in d["solvers"][0]:
        rows = [[f"{r['dim']}D", f"`{r['solver']}`", f"{r['particles']:,}", f"{r['particle_steps_per_second']:.3g}",
                 f"{r['ratio']:.2f}", f"{r['particle_seconds_per_second']:.0f}"] for r in d["solvers"]]
        out += ["Solvers side by side on the same dam break (each with its own defaults; no target):", "",
                _table(["dim", "solver", "particles", "particle-steps/s", "vs muller2003", "particle-s/s"], rows), ""]
    if d.get("solver_runs"):
        rows = [[f"`{r['solver']}`", f"{r['particles']:,}", f"{r['simulated']:.3g} s", f"{r['wall']:.3g} s",
                 str(r["steps"]), f"{1e3 * r['mean_dt']:.3g} ms", f"{r['throughput']:.0f}"] for r in d["solver_runs"]]
        out += [f"{d.get('span_scene', 'The 3D dam-break scene')} (`sphfluid bench --solvers`), "
                "particle-simulated-seconds per wall second:", "",
                _table(["solver", "particles", "simulated", "wall", "steps", "mean dt", "particle-s/s"], rows), ""]
    if d.get("scaling"):
        rows = [[f"{r['particles']:,}", f"{1e3 * r['all_pairs_seconds']:.3g} ms", f"{1e3 * r['grid_seconds']:.3g} ms",
                 f"{r['speedup']:.0f}x", str(r.get("mismatched_particles", 0))] for r in d["scaling"]]
        out += ["Neighbour search, 2D: the thesis' all-pairs search against the grid:", "",
                _table(["particles", "all pairs", "grid", "speed-up", "mismatched particles"], rows), ""]
    if "passed" in d:
        out += [f"{d['passed']} of {d['passed'] + d.get('failed', 0)} targets met.", ""]
    return "\n".join(out)


def render_all(directory: Path = BENCH_DIR) -> str:
    files = sorted(directory.glob("*.json"))
    if not files:
        return "No results files under `benchmarks/` yet; `sphfluid bench --json benchmarks/NAME.json` writes one.\n"
    return "\n".join(render_results(f.name, json.loads(f.read_text(encoding="utf-8"))) for f in files)


def _source_read(app, docname, source):
    if MARKER not in source[0]:
        return
    for f in sorted(BENCH_DIR.glob("*.json")):
        app.env.note_dependency(str(f))
    source[0] = source[0].replace(MARKER, render_all())


def setup(app):
    app.connect("source-read", _source_read)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
