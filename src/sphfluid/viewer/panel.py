"""The control panel and the statistics window, drawn with Dear ImGui each frame.

The parameter section is generated from the declarations (``sphfluid.params.for_solver``):
one widget per parameter of the active solver, grouped by ``Param.group``, with its
unit in the widget, its valid range as the widget's range, a log scale where
``Param.log``, and the declaration's doc as the tooltip. Parameters with
``rebuild=True`` are held as pending until Reset. Widget labels are the parameter
names (vectors: ``gravity x``, ``gravity y``, ...), which is also what the tests click.
"""

from __future__ import annotations

from functools import lru_cache
from typing import TYPE_CHECKING

import numpy as np
from imgui_bundle import imgui, implot

from .. import colormaps
from .. import scenes as _scenes
from .. import solvers as _solvers
from ..params import Param
from .overlay import OverlayItem

if TYPE_CHECKING:  # pragma: no cover
    from .app import ViewerApp

RED = imgui.ImVec4(1.0, 0.42, 0.38, 1.0)
AMBER = imgui.ImVec4(1.0, 0.78, 0.35, 1.0)
DIM = imgui.ImVec4(0.62, 0.65, 0.70, 1.0)
AXES = "xyz"
GROUP_TITLES = {"time": "Time step", "resolution": "Resolution (applies on reset)", "fluid": "Fluid",
                "forces": "Body forces", "boundary": "Walls and obstacles", "interaction": "Mouse push/pull",
                "numerics": "Numerics", "physics": "Physics"}
CLOSED_GROUPS = {"numerics"}


def _unit_suffix(unit: str) -> str:
    return "" if unit in ("", "1") else " " + unit.replace("%", "%%")


def _clean(v: float) -> float:
    """A float32 slider value as the float a person typed (6 significant digits)."""
    return float(f"{v:.6g}")


# slider flags, combined once (Python's enum arithmetic is slow enough to show in a frame)
_LINEAR = int(imgui.SliderFlags_.always_clamp | imgui.SliderFlags_.no_round_to_format)
_LOG = int(_LINEAR | imgui.SliderFlags_.logarithmic)
_SHORT_DELAY = imgui.HoveredFlags_.delay_short


def param_widget(p: Param, value, dim: int):
    """Draw the widget for one declaration; returns (changed, new value)."""
    flags = _LOG if p.log else _LINEAR
    fmt = "%.4g" + _unit_suffix(p.unit)
    if p.kind == "bool":
        return imgui.checkbox(p.name, bool(value))
    if p.kind == "int":
        hi = int(min(p.high, 2**31 - 1))
        changed, v = imgui.slider_int(p.name, int(value), int(p.low), hi, "%d" + _unit_suffix(p.unit), flags)
        _tooltip(p)
        return changed, int(v)
    if p.kind == "vector":
        out, changed = list(value), False
        for i in range(dim):
            c, v = imgui.slider_float(f"{p.name} {AXES[i]}", float(value[i]), p.low, p.high, fmt, flags)
            _tooltip(p)
            if c:
                out[i], changed = _clean(v), True
        return changed, tuple(out)
    changed, v = imgui.slider_float(p.name, float(value), p.low, p.high, fmt, flags)
    _tooltip(p)
    return changed, _clean(v)


def _tooltip(p: Param) -> None:
    if imgui.is_item_hovered(_SHORT_DELAY):
        sym = f" ({p.symbol})" if p.symbol else ""
        unit = "" if p.unit in ("", "1") else f" {p.unit}"
        lines = [f"{p.name}{sym}", p.doc, f"valid range [{p.low:g}, {p.high:g}]{unit}"
                 + ("  (log scale)" if p.log else "")]
        if p.rebuild:
            lines.append("Rebuilds the particles: applies on Reset.")
        lines.append("Ctrl+click to type a value.")
        imgui.set_tooltip("\n".join(lines))


@lru_cache(maxsize=1)
def _scene_names() -> tuple[str, ...]:
    """The built-in scenes (listed once: scenes.names() reads the library folder on every call)."""
    return tuple(_scenes.names())


@lru_cache(maxsize=1)
def _solver_names() -> tuple[str, ...]:
    return tuple(_solvers.names())


def _combo(label: str, current: str, items) -> str | None:
    """A combo over strings; returns the newly picked one or None."""
    picked = None
    if imgui.begin_combo(label, current):
        for item in items:
            sel, _ = imgui.selectable(item, item == current)
            if sel and item != current:
                picked = item
            if item == current:
                imgui.set_item_default_focus()
        imgui.end_combo()
    return picked


def draw_controls(app: "ViewerApp") -> None:
    c = app.controller
    imgui.push_item_width(imgui.get_content_region_avail().x * 0.58)

    # --- scene, solver, dimension -----------------------------------------------------
    label = c.scene_name if c.builtin else f"{c.scene_name} (file)"
    picked = _combo("scene", label, _scene_names())
    if picked is not None:
        app.switch_scene(picked)
    picked = _combo("solver", c.solver_name, _solver_names())
    if picked is not None:
        c.switch_solver(picked)
    imgui.begin_disabled(not c.builtin)
    if imgui.radio_button("2D", c.dim == 2) and c.dim != 2:
        app.switch_dim(2)
    imgui.same_line()
    if imgui.radio_button("3D", c.dim == 3) and c.dim != 3:
        app.switch_dim(3)
    imgui.end_disabled()
    imgui.same_line()
    imgui.text_colored(DIM, f"  {c.sim.state.n} particles")

    # --- running ----------------------------------------------------------------------
    imgui.separator()
    running = not c.paused
    if _button("Run", active=running):
        c.run()
    imgui.same_line()
    if _button("Pause", active=not running):
        c.pause()
    imgui.same_line()
    if imgui.button("Step"):
        c.step_once()
    imgui.same_line()
    if _button("Reset", active=bool(c.pending) or c.error is not None):
        app.reset()
    imgui.same_line()
    if imgui.button("Defaults"):
        c.reset_parameters()
    if imgui.is_item_hovered():
        imgui.set_tooltip("Every parameter back to the scene's value, then Reset.")
    changed, sub = imgui.slider_int("substeps / frame", c.substeps, 1, 100, "%d",
                                    imgui.SliderFlags_.always_clamp | imgui.SliderFlags_.logarithmic)
    if changed:
        c.substeps = max(1, int(sub))
    # the time and step are in Stats and the view's title: this panel then changes only when
    # it is used, and a frame need not draw it again when the live figures refresh
    imgui.text_colored(DIM, "running" if running else "paused")
    imgui.text_colored(DIM, "keys: space run/pause, s step, r reset, q quit")
    app.shown_error = c.error
    if c.error:
        imgui.push_style_color(imgui.Col_.text, RED)
        imgui.text_wrapped("Stopped by the stability guard: " + c.error if "unstable" in c.error else c.error)
        imgui.pop_style_color()
        imgui.text_wrapped("Press Reset (r) to rebuild; it puts back the values that last ran stably.")
    if c.notice:
        imgui.push_style_color(imgui.Col_.text, AMBER)
        imgui.text_wrapped(c.notice)
        imgui.pop_style_color()

    # --- parameters, generated from the declarations ------------------------------------
    groups: dict[str, list[Param]] = {}
    decls = c.parameters()
    app.shown_parameters = [p.name for p in decls]
    for p in decls:
        groups.setdefault(p.group, []).append(p)
    for group, decls in groups.items():
        flags = 0 if group in CLOSED_GROUPS else imgui.TreeNodeFlags_.default_open
        if not imgui.collapsing_header(GROUP_TITLES.get(group, group.title()), flags):
            continue
        for p in decls:
            pending = p.name in c.pending
            if pending:
                imgui.push_style_color(imgui.Col_.text, AMBER)
            changed, v = param_widget(p, c.value(p.name), c.dim)
            if pending:
                imgui.pop_style_color()
            if changed:
                c.set_parameter(p.name, v)
        if group == "time":
            imgui.text_colored(DIM, f"the guard's limits allow dt <= {c.sim.suggested_time_step():.3g} s")
    if c.pending:
        imgui.text_colored(AMBER, "Amber values apply on Reset.")

    # --- display ------------------------------------------------------------------------
    if imgui.collapsing_header("Display", imgui.TreeNodeFlags_.default_open):
        d = c.display
        picked = _combo("colour by", d.quantity, list(colormaps.QUANTITIES))
        if picked is not None:
            c.set_quantity(picked)
        picked = _combo("colour map", d.colormap, colormaps.names())
        if picked is not None:
            d.colormap = picked
        _, d.auto_range = imgui.checkbox("auto range", d.auto_range)
        if not d.auto_range:
            changed, rng = imgui.input_float2("range", list(d.value_range), "%.4g")
            if changed and rng[1] > rng[0]:
                d.value_range = (float(rng[0]), float(rng[1]))
        _, d.particle_scale = imgui.slider_float("particle size", d.particle_scale, 0.2, 4.0, "%.2f x spacing")
        _, d.show_obstacles = imgui.checkbox("obstacles", d.show_obstacles)
        imgui.same_line()
        _, app.pull_mode = imgui.checkbox("left-drag pulls", app.pull_mode)
        if imgui.button("Fit view"):
            app.fit_camera()
        imgui.same_line()
        hint = ("right-drag: pan, wheel: zoom" if c.dim == 2
                else "right-drag: orbit, middle-drag: pan, wheel: zoom")
        imgui.text_colored(DIM, f"left-drag: push (shift: pull); {hint}")

    # --- capture ------------------------------------------------------------------------
    if imgui.collapsing_header("Capture", imgui.TreeNodeFlags_.default_open):
        if imgui.button("Screenshot"):
            app.screenshot()
        imgui.same_line()
        rec = app.recorder is not None
        imgui.begin_disabled(rec)
        if imgui.button("Record MP4"):
            app.toggle_recording()
        imgui.end_disabled()
        imgui.same_line()
        imgui.begin_disabled(not rec)
        if imgui.button("Stop"):
            app.toggle_recording()
        imgui.end_disabled()
        if app.recorder is not None:
            imgui.same_line()
            imgui.text_colored(RED, f"REC {app.recorder.frames} frames")
        imgui.text_colored(DIM, f"saves to {app.output_dir}")
    imgui.pop_item_width()


def _button(label: str, active: bool = False) -> bool:
    if active:
        imgui.push_style_color(imgui.Col_.button, imgui.get_style_color_vec4(imgui.Col_.button_active))
    clicked = imgui.button(label)
    if active:
        imgui.pop_style_color()
    return clicked


def draw_stats(app: "ViewerApp") -> None:
    """The live figures and strip charts, from the few-times-a-second snapshot (controller.PanelFigures)."""
    c = app.controller
    s = c.figures.get(c)
    rows = (
        ("fps", f"{s['fps']:.1f}", "frame", f"{s['frame_ms']:.1f} ms"),
        ("sim", f"{s['sim_ms']:.1f} ms", "draw", f"{s['draw_ms']:.1f} ms"),
        ("time", f"{s['time']:.4f} s", "step", f"{s['step']}"),
        ("particles", f"{s['particles']}", "steps/s", f"{s['steps_per_second']:.0f} ({c.substeps}/frame)"),
        ("max density error", f"{100 * s['density_error_max']:.2f} %", "", ""),
        ("kinetic energy", f"{s['kinetic_energy']:.4g} J" + (" per m" if c.dim == 2 else ""), "", ""),
    )
    if imgui.begin_table("stats", 4, imgui.TableFlags_.sizing_stretch_prop):
        for row in rows:
            imgui.table_next_row()
            for i, cell in enumerate(row):
                imgui.table_next_column()
                if i % 2 == 0:
                    imgui.text_colored(DIM, cell)
                else:
                    imgui.text(cell)
        imgui.end_table()
    t = s["plot_time"]
    sensors = s.get("plot_sensors", {})
    charts = 2 + len(sensors)
    h = max(60.0, (imgui.get_content_region_avail().y - charts * imgui.get_text_line_height_with_spacing() - 8)
            / charts)
    # no frame, no x grid, no mouse read-out: each is vertices and blended pixels every frame
    flags = (implot.Flags_.no_legend | implot.Flags_.no_title | implot.Flags_.no_menus | implot.Flags_.no_frame
             | implot.Flags_.no_mouse_text | implot.Flags_.no_box_select | implot.Flags_.no_inputs)
    for title, ys, unit in (("max density error", s["plot_density_error"], "%"),
                            ("kinetic energy", s["plot_kinetic_energy"], "J")):
        imgui.text_colored(DIM, f"{title} [{unit}] against simulated time [s]")
        if implot.begin_plot(f"{title}##strip", imgui.ImVec2(-1, h), flags):
            # limits set from the data, not ImPlot's auto-fit: that follows the data a frame
            # late, which would change the panel's pixels on the frame after each refresh too
            implot.setup_axes("", "", implot.AxisFlags_.no_label | implot.AxisFlags_.no_grid_lines,
                              implot.AxisFlags_.no_label)
            implot.setup_axes_limits(*_limits(t, ys), implot.Cond_.always)
            try:
                if len(t) > 1:
                    implot.plot_line(title, t, ys)  # contiguous float64 arrays (PanelFigures makes them so)
            finally:
                implot.end_plot()
    draw_sensor_charts(sensors, h)


def draw_sensor_charts(groups: dict, h: float) -> None:
    """One live chart per unit of the scene's probes and gauges (controller.SensorHistory), with a legend."""
    flags = (implot.Flags_.no_title | implot.Flags_.no_menus | implot.Flags_.no_frame
             | implot.Flags_.no_mouse_text | implot.Flags_.no_box_select | implot.Flags_.no_inputs)
    for unit, (t, lines) in groups.items():
        imgui.text_colored(DIM, f"probes and gauges [{unit}] against simulated time [s]")
        if implot.begin_plot(f"sensors {unit}##sensors", imgui.ImVec2(-1, h), flags):
            finite = [v[np.isfinite(v)] for _, v in lines]
            allv = np.concatenate(finite) if finite else np.zeros(0)
            implot.setup_axes("", "", implot.AxisFlags_.no_label | implot.AxisFlags_.no_grid_lines,
                              implot.AxisFlags_.no_label)
            implot.setup_axes_limits(*_limits(t, allv if allv.size else np.zeros(1)), implot.Cond_.always)
            try:
                if len(t) > 1:
                    for header, ys in lines:  # NaN (a dry point) leaves a gap in the line
                        implot.plot_line(header, t, ys)
            finally:
                implot.end_plot()


def _limits(t, ys) -> tuple[float, float, float, float]:
    """Axis limits for a strip chart: all of t, and ys with 5 % headroom (a flat line gets a unit band)."""
    if len(t) < 2 or len(ys) == 0:
        return 0.0, 1.0, 0.0, 1.0
    lo, hi = float(min(0.0, ys.min())), float(ys.max())
    pad = 0.05 * (hi - lo) if hi > lo else 0.5 * max(abs(hi), 1.0)
    return float(t[0]), float(t[-1]) if t[-1] > t[0] else float(t[0]) + 1e-9, lo - (pad if lo < 0 else 0.0), hi + pad


def colorbar_item(origin, size, name: str, value_range, label: str) -> OverlayItem:
    """A horizontal colour bar with its range and label, sampled from the shader's table (overlay.py)."""
    x0, y0 = origin
    w, h = size
    lo, hi = value_range
    lo_txt, hi_txt = f"{lo:.4g}", f"{hi:.4g}"
    line = imgui.get_text_line_height()
    tw = imgui.calc_text_size(hi_txt).x
    boxes = ((x0 - 6, y0 - 20, x0 + w + 6, y0 + h + 22),
             (x0, y0 - 18, x0 + imgui.calc_text_size(label).x, y0 - 18 + line),
             (x0, y0 + h + 3, x0 + imgui.calc_text_size(lo_txt).x, y0 + h + 3 + line),
             (x0 + w - tw, y0 + h + 3, x0 + w, y0 + h + 3 + line))

    def draw(draw_list) -> None:
        table = colormaps.lut(name)
        segments = 24
        draw_list.add_rect_filled(imgui.ImVec2(x0 - 6, y0 - 20), imgui.ImVec2(x0 + w + 6, y0 + h + 22),
                                  imgui.get_color_u32(imgui.ImVec4(0.0, 0.0, 0.0, 0.55)), 4.0)
        for i in range(segments):
            a = table[int(i / segments * (colormaps.LUT_SIZE - 1))]
            b = table[int((i + 1) / segments * (colormaps.LUT_SIZE - 1))]
            ca = imgui.get_color_u32(imgui.ImVec4(float(a[0]), float(a[1]), float(a[2]), 1.0))
            cb = imgui.get_color_u32(imgui.ImVec4(float(b[0]), float(b[1]), float(b[2]), 1.0))
            p0 = imgui.ImVec2(x0 + w * i / segments, y0)
            p1 = imgui.ImVec2(x0 + w * (i + 1) / segments, y0 + h)
            draw_list.add_rect_filled_multi_color(p0, p1, ca, cb, cb, ca)
        white = imgui.get_color_u32(imgui.ImVec4(0.92, 0.94, 0.97, 1.0))
        draw_list.add_text(imgui.ImVec2(x0, y0 - 18), white, label)
        draw_list.add_text(imgui.ImVec2(x0, y0 + h + 3), white, lo_txt)
        draw_list.add_text(imgui.ImVec2(x0 + w - tw, y0 + h + 3), white, hi_txt)

    return OverlayItem(key=(tuple(origin), tuple(size), name, lo_txt, hi_txt, label), boxes=boxes, draw=draw)
