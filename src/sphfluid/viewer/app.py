"""The window: hello_imgui (GLFW + OpenGL 3) with a docked layout, input and capture.

Layout: the control panel (``Controls``) and the live statistics with ImPlot strip
charts (``Stats``) dock in the left column; the fluid view is the dock space's central
node, left empty, on the right.

One frame:
 1. ``pre_new_frame``: the frame clock ticks, the simulation advances a fixed number of
    substeps (``ViewerController.advance``), so a run is reproducible, then the frame
    pacing waits for the frame's slot (``--max-fps``; see ``_pace``);
 2. ``custom_background``: on software OpenGL, the sentinel pixel tells whether the
    last frame's pixels survived the swap (compositor.py); nothing is drawn here;
 3. ``show_gui``: the fluid view's rectangle is read from the dock space, the mouse over
    it becomes push/pull (``sim.set_interaction``) or camera moves, the overlay items
    (colour bar, title, cursor circle) are laid out; keys (space, s, r, q);
    ``Controls`` and ``Stats`` are drawn by panel.py;
 4. ``before_imgui_render``: every window is built, only ImGui's Render() is left; the
    compositor decides from the windows' draw lists whether this is a full frame (the
    whole window cleared, everything drawn) or one that keeps the panels and repaints
    only the changed tiles of the view; the renderer draws the particles in the view's
    rectangle; a screenshot or recording reads the picture back here; then the overlay
    items that must be drawn again go into ImGui's background draw list (overlay.py);
 5. ImGui's back end draws the (possibly emptied) draw lists; ``before_swap`` writes
    the sentinel pixel; the buffers swap.

The Dear ImGui Test Engine is switched on when tests are registered
(``ViewerApp.run(register_tests=...)``), which is how tests/viewer drives the window.
"""

from __future__ import annotations

import os
import sys
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
from imgui_bundle import hello_imgui, imgui, immapp

from .. import colormaps
from .. import scenes as _scenes
from ..params import Params
from ..simulation import Simulation
from . import capture, panel
from .camera import Camera2D, Camera3D
from .compositor import Compositor, imgui_frame, mark_tiles
from .controller import CpuMeter, ViewerController
from .overlay import OverlayItem, OverlayKeeper
from .renderer import BACKGROUND, Renderer, software_renderer

DEFAULT_SUBSTEPS = 4
DEFAULT_MAX_FPS = 60.0
BENCHMARK_WARMUP_FRAMES = 10


@dataclass
class ViewerOptions:
    """What ``sphfluid view`` was asked for (the CLI fills this from its arguments)."""

    scene: str = _scenes.DEFAULT_SCENE
    dim: int | None = None
    solver: str | None = None
    sets: list[str] = field(default_factory=list)   # "key=value", as --set
    substeps: int = DEFAULT_SUBSTEPS
    paused: bool = False
    benchmark_frames: int = 0                       # > 0: run that many frames, print timings, exit
    exit_after_frames: int = 0                      # > 0: quit after that many frames
    window_size: tuple[int, int] = (1280, 800)
    window_screenshot: Path | None = None           # save the whole window as PNG on exit
    output_dir: Path = Path(".")                    # where Screenshot and Record save
    msaa: int | None = None                         # window anti-aliasing samples; None: 0 on software GL
    vsync: bool | None = None                       # None: on, except when benchmarking
    max_fps: float | None = None                    # frame pacing; None: 60, unlimited when benchmarking; 0: none
    particle_renderer: str = "auto"                 # particles: "gl" points, "cpu" splat, "auto" (cpu on software GL)
    full_redraw: bool = False                       # never keep the last frame's pixels (compositor.py)


def build_simulation(options: ViewerOptions) -> Simulation:
    scene = _scenes.load(options.scene, options.dim)
    params = Params(scene.dim, scene.parameters, options.solver or scene.solver)
    for assignment in options.sets:
        params.set_from_text(assignment)
    return Simulation(scene, params, options.solver)


def software_gl_likely() -> bool:
    """True where OpenGL is probably Mesa's software rasteriser (no GPU device node)."""
    if os.environ.get("LIBGL_ALWAYS_SOFTWARE", "") not in ("", "0"):
        return True
    if os.environ.get("GALLIUM_DRIVER", "") in ("llvmpipe", "softpipe", "lavapipe"):
        return True
    return sys.platform.startswith("linux") and not any(Path("/dev/dri").glob("renderD*"))


def _guarded(app: "ViewerApp", fn: Callable[[], None]) -> Callable[[], None]:
    """Run a frame callback so that a Python error is reported in the panel, not fatal.

    An exception escaping into hello_imgui's C++ loop would end the process; a viewer
    bug should cost one frame's drawing and a message instead. ImGui's own error
    recovery (enabled in _post_init) closes whatever the interrupted code left open.
    """
    def call() -> None:
        try:
            fn()
        except Exception as exc:
            app.internal_errors += 1
            if app.internal_errors <= 3:
                traceback.print_exc()
            app.controller.notice = f"viewer error ({type(exc).__name__}: {exc}); see the terminal"
    return call


class ViewerApp:
    """The window around one ViewerController; ``run()`` blocks until it closes."""

    def __init__(self, options: ViewerOptions | None = None, sim: Simulation | None = None):
        self.options = options or ViewerOptions()
        # a built-in name (switchable between 2D and 3D) or a scene file's path
        scene_name = str(self.options.scene) if sim is None else sim.scene.name
        sim = sim if sim is not None else build_simulation(self.options)
        self.controller = ViewerController(sim, scene_name, self.options.substeps, self.options.paused)
        self.output_dir = Path(self.options.output_dir)
        self.view_origin = (0.0, 0.0)              # fluid view's top-left, screen pixels
        self.view_size = (0, 0)
        self.camera: Camera2D | Camera3D = self._new_camera()
        self._camera_generation = -1
        self.renderer = None
        self.recorder: capture.Recorder | None = None
        self.pull_mode = False
        self.shown_error: str | None = None       # what the panel last showed in red (tests read it)
        self.shown_parameters: list[str] = []     # the declarations the panel last drew widgets for
        self.last_screenshot: Path | None = None
        self.frames = 0
        self.benchmark: dict | None = None
        self._cpu = CpuMeter()
        self.exit_code = 0
        self.internal_errors = 0                   # Python errors caught in frame callbacks
        self._mouse_world: np.ndarray | None = None
        self.compositor: Compositor | None = None
        self._next_frame_at: float | None = None  # the frame pacing's schedule (perf_counter seconds)
        self._last_rect: tuple[int, int, int, int] | None = None  # the view, framebuffer pixels, last frame
        self._draw_this_frame = False
        self._want_screenshot = False
        self._drag_button = None
        self.view_hovered = False
        self.overlay_items: dict[str, OverlayItem] = {}   # what goes over the view this frame (overlay.py)
        self._overlay_keeper = OverlayKeeper()
        self._cursor_box = None   # ImGui's software cursor last frame: (box, over the panels)
        self.window_image: np.ndarray | None = None  # the whole window, as swapped (capture_window)
        self.window_image_plan = None                # the compositor's plan of that frame
        self._want_window_image = False   # asked for (capture_window) ...
        self._capture_window_now = False  # ... and armed by the next frame's _compose
        self._floating: dict[str, bool] = {}
        self.camera_moved = False                  # once the user pans/zooms, resizes keep the view

    # --- actions the panel and keys share ---------------------------------------------
    def reset(self) -> None:
        self.controller.set_interaction(None, 0)
        self.controller.reset()

    def switch_scene(self, name: str) -> None:
        self.controller.switch_scene(name)

    def switch_dim(self, dim: int) -> None:
        self.controller.switch_dim(dim)

    def fit_camera(self) -> None:
        if self.camera.dim != self.controller.dim:
            self.camera = self._new_camera()
        g = self.controller.sim.geometry
        self.camera.fit(g.lower, g.upper)
        self._camera_generation = self.controller.scene_generation
        self.camera_moved = False

    def _new_camera(self):
        w, h = self.view_size if self.view_size[0] else (800, 600)
        return Camera2D(w, h) if self.controller.dim == 2 else Camera3D(w, h)

    def screenshot(self) -> None:
        """Save the fluid view as PNG (in output_dir) once this frame's picture is drawn."""
        self._want_screenshot = True

    def capture_window(self) -> None:
        """Read the whole window back into ``window_image`` ((h, w, 3) uint8, top row first) as the
        next frame to be composed is swapped (the tests compare kept and full frames with it)."""
        self._want_window_image = True

    def toggle_recording(self) -> None:
        if self.recorder is not None:
            path = self.recorder.close()
            self.controller.notice = f"saved {path} ({self.recorder.frames} frames)"
            self.recorder = None
            return
        if self.renderer is None:
            return
        path = capture.timestamped(self.output_dir, "sphfluid-view", ".mp4")
        try:
            self.recorder = capture.Recorder(path, self.renderer.rect[2:])
        except Exception as exc:  # no ffmpeg binary, unwritable folder, ...
            self.controller.notice = f"cannot record: {exc}"

    def quit(self) -> None:
        hello_imgui.get_runner_params().app_shall_exit = True

    # --- frame callbacks --------------------------------------------------------------
    def _post_init(self) -> None:
        # moderngl attaches to the GL context hello_imgui has just made
        self.renderer = Renderer(particle_renderer=self.options.particle_renderer)
        self.compositor = Compositor(enabled=not self.options.full_redraw and software_renderer(self.renderer.ctx))
        io = imgui.get_io()
        io.config_error_recovery = True
        io.config_error_recovery_enable_assert = False

    @property
    def max_fps(self) -> float:
        if self.options.max_fps is not None:
            return float(self.options.max_fps)
        return 0.0 if self.options.benchmark_frames else DEFAULT_MAX_FPS

    def _pace(self) -> None:
        """Wait, between the frame's simulation and its drawing, for the frame's slot on a fixed
        schedule of 1 / max_fps.

        The schedule is kept (a late frame does not shift the next ones) unless a frame
        ran more than a whole period late. The wait is recorded as idle time, so the
        benchmark's drawing time stays the time spent drawing. It comes after the
        simulation, not before: the solver's worker threads poll for work a little
        while after a step (parallel.py), and doing that during the wait, not during
        the drawing, spares the drawing thread their fight for the GIL (measured:
        docs/developer/performance.md).
        """
        fps = self.max_fps
        if fps <= 0:
            return
        period = 1.0 / fps
        now = time.perf_counter()
        due = self._next_frame_at
        if due is not None and now < due:
            time.sleep(due - now)
            self.controller.clock.add_idle(time.perf_counter() - now)
            now = due
        self._next_frame_at = due + period if due is not None and now - due < period else now + period

    def _pre_new_frame(self) -> None:
        c = self.controller
        c.clock.frame_started()
        bench = self.options.benchmark_frames
        if bench and len(c.clock.frame) == BENCHMARK_WARMUP_FRAMES:
            self._cpu.start(c.clock)
        if bench and len(c.clock.frame) >= bench + BENCHMARK_WARMUP_FRAMES and self.benchmark is None:
            self.benchmark = c.clock.summary(skip=BENCHMARK_WARMUP_FRAMES)
            self.benchmark.update(self._cpu.stop(c.clock, self.benchmark["frames"]))
            self.quit()
        if self.options.exit_after_frames and self.frames >= self.options.exit_after_frames:
            self.quit()
        c.advance()
        if self.renderer is not None and self._last_rect is not None:
            # the particle image is made on a helper thread, during the pacing's wait or
            # while ImGui builds the panels
            self.renderer.prepare(c, self.camera, self._last_rect)
        self._pace()

    def _show_gui(self) -> None:
        """Called every frame inside the main dock space: the fluid view, then keyboard shortcuts."""
        self.frames += 1
        self._fluid_view()
        io = imgui.get_io()
        if io.want_text_input:
            return
        c = self.controller
        if imgui.is_key_pressed(imgui.Key.space, False):
            c.toggle()
        if imgui.is_key_pressed(imgui.Key.s, False):
            c.step_once()
        if imgui.is_key_pressed(imgui.Key.r, False):
            self.reset()
        if imgui.is_key_pressed(imgui.Key.q, False):
            self.quit()

    def _view_rect(self) -> tuple[float, float, float, float] | None:
        """(x, y, w, h) in screen pixels of the dock space's central node: the fluid view."""
        dock_id = hello_imgui.get_runner_params().docking_params.dock_space_id_from_name("MainDockSpace")
        if dock_id is None:
            return None
        node = imgui.internal.dock_builder_get_central_node(dock_id)
        if node is None:
            return None
        return node.pos.x, node.pos.y, node.size.x, node.size.y

    def _fluid_view(self) -> None:
        """Lay out the view and read the mouse; the picture itself is drawn in _compose.

        The view is the dock space's central node, left empty: with hello_imgui's
        pass-through central node nothing of ImGui's is drawn there, so the particles
        drawn in _compose show through without an extra full-view quad.
        """
        c = self.controller
        rect = self._view_rect()
        if rect is None or rect[2] < 16 or rect[3] < 16:
            return
        x, y, w, h = rect
        w, h = int(w), int(h)
        resized = self.view_size != (w, h)
        self.view_origin, self.view_size = (x, y), (w, h)
        if self.camera.dim != c.dim or self._camera_generation != c.scene_generation:
            self.camera = self._new_camera()
            self.camera.resize(w, h)
            self.fit_camera()
        if resized:
            self.camera.resize(w, h)
            if not self.camera_moved:
                self.fit_camera()
        self._draw_this_frame = True
        io = imgui.get_io()
        mx, my = io.mouse_pos.x, io.mouse_pos.y
        hovered = (x <= mx < x + w and y <= my < y + h and not io.want_capture_mouse)
        for button in (imgui.MouseButton_.left, imgui.MouseButton_.right, imgui.MouseButton_.middle):
            if self._drag_button is None and hovered and imgui.is_mouse_clicked(button):
                self._drag_button = button
        if self._drag_button is not None and not imgui.is_mouse_down(self._drag_button):
            self._drag_button = None
        self.view_hovered = hovered
        self._mouse((x, y), hovered, self._drag_button)
        self.overlay_items = self._overlay_items((x, y), w, h)

    def _frame_begins(self) -> None:
        """hello_imgui's custom_background, at the frame's start: did the last frame's pixels survive?

        Nothing is drawn here (everything is drawn in _compose, once ImGui's frame is
        known); the callback being set also keeps hello_imgui from clearing the window.
        """
        comp = self.compositor
        if self.renderer is None or comp is None or not comp.enabled:
            return
        ctx = self.renderer.ctx
        ctx.screen.use()
        comp.sentinel_read(ctx.screen.read(viewport=(0, 0, 1, 1), components=3, alignment=1)[:3])

    def _compose(self) -> None:
        """hello_imgui's before_imgui_render: decide the frame (compositor.py), draw the particles.

        Every window has been built by now (only ImGui's Render() follows), so the draw
        lists are known before anything is drawn: a frame whose panels are unchanged
        keeps their pixels, and their draw lists are emptied, so that ImGui's back end
        draws only the overlay.
        """
        r, c = self.renderer, self.controller
        if r is None:
            return
        frame = imgui_frame()
        self._capture_window_now, self._want_window_image = self._want_window_image, False
        io = imgui.get_io()
        sx, sy = io.display_framebuffer_scale.x, io.display_framebuffer_scale.y
        fb_h = int(round(io.display_size.y * sy))
        rect = view_px = grid = key = None
        # a scene or dimension switched by the panel this frame gets its camera next frame
        camera_current = self.camera.dim == c.dim and self._camera_generation == c.scene_generation
        if self._draw_this_frame and camera_current:
            x0, y0 = self.view_origin
            w, h = self.view_size
            view_px = (x0, y0, float(w), float(h))
            rect = (int(round(x0 * sx)), fb_h - int(round((y0 + h) * sy)), int(round(w * sx)), int(round(h * sy)))
            grid = r.tile_grid(c.dim, rect)
            key = (rect, self.camera.matrix().tobytes(), id(c.sim.geometry), c.display.show_obstacles, c.dim)
        self._draw_this_frame = False
        # ImGui's software mouse cursor (io.mouse_draw_cursor, which the test engine turns on)
        # is drawn in Render(), after everything here: over the view it is an overlay item
        # drawn every frame; over (or just off) the panels it makes the frame a full one
        cursor, must_redraw = self._software_cursor(io, view_px)
        plan = self.compositor.plan(frame, view_px, grid, key, must_redraw=must_redraw)
        c.clock.mark_kept(plan.keep_panels)
        if plan.full:
            r.clear_window()
        for x, y, w, h in plan.clear_rects:  # windows drawn again alone (compositor.py)
            x0, x1 = int(np.floor(x * sx)), int(np.ceil((x + w) * sx))
            top, bottom = int(np.floor(y * sy)), int(np.ceil((y + h) * sy))
            r.clear_area((x0, fb_h - bottom, x1 - x0, bottom - top))
        self._last_rect = rect
        items = self.overlay_items if rect is not None else {}
        if cursor is not None and rect is not None:
            items = {**items, "cursor": cursor}
        self.overlay_items = {}
        keeper = self._overlay_keeper

        def tiles_of(boxes):
            return self._tiles_under(boxes, view_px, grid, sy)

        if plan.full or grid is None:
            chosen = keeper.frame(items, tiles_of, None)[0] if grid is not None else list(items)
            repaint = None
        else:
            # a screenshot or video frame is read before the overlay is drawn: every item
            # is then drawn again, so none of last frame's stays in the picture read
            force = self._want_screenshot or self.recorder is not None
            chosen = []

            def repaint(particle_tiles):  # the renderer asks once the particles are splatted
                names, tiles = keeper.frame(items, tiles_of, particle_tiles, force=force)
                chosen.extend(names)
                return tiles
        if grid is None:
            keeper.forget()
        if rect is not None:
            r.pixel_scale = sy
            c.clock.add_particles(r.render(c, self.camera, rect, clear=False, repaint=repaint))
            if self._want_screenshot:
                self._want_screenshot = False
                path = capture.timestamped(self.output_dir, "sphfluid-view", ".png")
                capture.save_png(r.read(), path)
                self.last_screenshot = path
                c.notice = f"saved {path}"
            if self.recorder is not None:
                self.recorder.add(r.read())
        background = imgui.get_background_draw_list()
        for name in chosen:
            if items[name].draw is not None:
                items[name].draw(background)
        if plan.keep_panels:
            Compositor.strip(frame, keep=plan.redraw)

    def _software_cursor(self, io, view_px) -> tuple[OverlayItem | None, str]:
        """ImGui's own cursor as an overlay item (when it is drawn and in the view), or why a full frame."""
        last, self._cursor_box = self._cursor_box, None
        if not io.mouse_draw_cursor:
            return None, "software cursor was over the panels" if last is not None and last[1] else ""
        mx, my = io.mouse_pos.x, io.mouse_pos.y
        if not (abs(mx) < 1e7 and abs(my) < 1e7):   # no mouse: -FLT_MAX
            return None, ""
        box = (mx - 2.0, my - 2.0, mx + 34.0, my + 34.0)   # the largest of ImGui's cursors, with its shadow
        inside = view_px is not None and (view_px[0] <= box[0] and box[2] <= view_px[0] + view_px[2]
                                          and view_px[1] <= box[1] and box[3] <= view_px[1] + view_px[3])
        self._cursor_box = (box, not inside)
        if not inside or (last is not None and last[1]):
            return None, "software cursor over the panels"
        return OverlayItem(key=(mx, my, imgui.get_mouse_cursor()), boxes=(box,), draw=None, always=True), ""

    @staticmethod
    def _tiles_under(boxes, view_px, grid, scale: float) -> np.ndarray:
        mask = np.zeros(grid, dtype=np.uint8)
        mark_tiles(mask, np.asarray(boxes, dtype=np.float64).reshape(-1, 4), view_px, scale)
        return mask

    def _before_swap(self) -> None:
        """Write the sentinel pixel that the next frame reads back (compositor.py)."""
        comp = self.compositor
        if self.renderer is not None and self._capture_window_now:
            self._capture_window_now = False
            ctx = self.renderer.ctx
            ctx.screen.use()
            w, h = ctx.screen.size
            data = ctx.screen.read(viewport=(0, 0, w, h), components=3, alignment=1)
            self.window_image = np.frombuffer(data, np.uint8).reshape(h, w, 3)[::-1].copy()
            self.window_image_plan = comp.last_plan if comp is not None else None
        if self.renderer is None or comp is None or not comp.enabled:
            return
        rgb = comp.sentinel_color(self.frames, BACKGROUND)
        ctx = self.renderer.ctx
        ctx.screen.use()
        ctx.clear(rgb[0] / 255.0, rgb[1] / 255.0, rgb[2] / 255.0, 1.0, viewport=(0, 0, 1, 1))
        ctx.scissor = None
        comp.sentinel_written(rgb)

    def _mouse(self, origin, hovered: bool, drag) -> None:
        """Left-drag: push (shift or "left-drag pulls": pull); right: pan (2D) / orbit (3D); wheel: zoom."""
        c, cam, io = self.controller, self.camera, imgui.get_io()
        mouse = np.array([io.mouse_pos.x - origin[0], io.mouse_pos.y - origin[1]])
        left = drag == imgui.MouseButton_.left
        right = drag == imgui.MouseButton_.right
        middle = drag == imgui.MouseButton_.middle
        orbit_with_left = left and io.key_alt
        through = c.sim.state.x.mean(axis=0) if c.dim == 3 and (hovered or left) else None
        if left and not orbit_with_left:
            self._mouse_world = cam.pick(mouse, through)
            sign = -1 if (io.key_shift or self.pull_mode) else 1
            c.set_interaction(self._mouse_world, sign)
        else:
            if c.interaction_sign != 0:
                c.set_interaction(None, 0)
            self._mouse_world = cam.pick(mouse, through) if hovered else None
        d = io.mouse_delta
        if (d.x or d.y) and (right or middle or orbit_with_left):
            self.camera_moved = True
            if c.dim == 2:
                cam.pan(d.x, d.y)
            elif right or orbit_with_left:
                cam.orbit(d.x, d.y)
            else:
                cam.pan(d.x, d.y)
        if hovered and io.mouse_wheel:
            self.camera_moved = True
            cam.zoom(1.15 ** io.mouse_wheel, about=mouse)

    def _overlay_items(self, origin, w: int, h: int) -> dict[str, OverlayItem]:
        """Colour bar, title line, guard notice and cursor circle over the view (overlay.py).

        Built while ImGui lays out the frame, drawn into ImGui's background draw list by
        _compose once it is known which of them the frame must draw again.
        """
        ox, oy = float(origin[0]), float(origin[1])
        c = self.controller
        d = c.display
        q = colormaps.QUANTITIES[d.quantity]
        items: dict[str, OverlayItem] = {}
        bar_w = min(260.0, 0.4 * w)
        items["colour bar"] = panel.colorbar_item((ox + 16, oy + h - 40), (bar_w, 12.0), d.colormap,
                                                  tuple(d.value_range), f"{q.label} [{q.unit}]")
        fig = c.figures.get(c)
        title = (f"{c.scene_name} {c.dim}D  {c.solver_name}  t = {fig['time']:.3f} s  "
                 f"{fig['particles']} particles  {fig['fps']:.0f} fps" + ("  [paused]" if c.paused else ""))
        lines = [("title", title, 8, (0.92, 0.94, 0.97, 1.0))]
        if c.error:
            lines.append(("guard", "Paused by the stability guard: see the panel, then Reset (r).", 28,
                          (1.0, 0.45, 0.4, 1.0)))
        line_h = imgui.get_text_line_height()
        for name, text, dy, rgba in lines:
            pos = (ox + 10, oy + dy)
            box = (pos[0], pos[1], pos[0] + imgui.calc_text_size(text).x, pos[1] + line_h)
            items[name] = OverlayItem(key=(text, pos, rgba), boxes=(box,), draw=_text_drawer(pos, rgba, text))
        # the push/pull circle: its radius is the interaction_radius parameter
        center = c.interaction_center if c.interaction_sign else self._mouse_world
        if center is not None:
            radius_m = c.sim.params.interaction_radius
            if c.dim == 2:
                px = self.camera.world_to_screen(center)
                rad = radius_m * self.camera.pixels_per_metre
            else:
                px = self.camera.world_to_screen(np.asarray(center))
                depth = float(np.linalg.norm(np.asarray(center) - self.camera.eye()))
                rad = radius_m * self.camera.sprite_scale() / max(depth, 1e-6)
            alpha = 0.9 if c.interaction_sign else 0.35
            col = (1.0, 0.8, 0.3) if c.interaction_sign < 0 else (1.0, 1.0, 1.0)
            cx, cy, rad = round(ox + float(px[0]), 2), round(oy + float(px[1]), 2), round(float(rad), 2)
            items["circle"] = OverlayItem(key=(cx, cy, rad, col, alpha),
                                          boxes=((cx - rad - 2, cy - rad - 2, cx + rad + 2, cy + rad + 2),),
                                          draw=_circle_drawer((cx, cy), rad, (*col, alpha)))
        items.update(self._sensor_items(ox, oy))
        return items

    def _sensor_items(self, ox: float, oy: float) -> dict[str, OverlayItem]:
        """A marker at every probe point and a line along every gauge, with their names (overlay.py)."""
        items: dict[str, OverlayItem] = {}
        rgba = (1.0, 0.35, 0.85, 0.95)
        for kind, name, pts in self.controller.sensor_history.markers():
            px = [tuple(round(float(v), 1) for v in self.camera.world_to_screen(np.asarray(p, float)))
                  for p in pts]
            px = [(ox + a, oy + b) for a, b in px]
            xs, ys = [p[0] for p in px], [p[1] for p in px]
            box = (min(xs) - 6, min(ys) - 6, max(xs) + 6 + imgui.calc_text_size(name).x,
                   max(ys) + 6 + imgui.get_text_line_height())
            items[f"{kind} {name}"] = OverlayItem(key=(kind, tuple(px)), boxes=(box,),
                                                  draw=_sensor_drawer(kind, px, name, rgba))
        return items

    def _window(self, title: str, draw: Callable[["ViewerApp"], None]) -> Callable[[], None]:
        """A docked panel window whose background is the window's clear colour.

        On a software rasteriser every blended pixel costs: ImGui's window backgrounds
        (the dock host's behind the panels, and each panel's) were most of the drawing
        time of a frame. So the style's window background is transparent (_setup_style)
        and the panels show the colour the whole window is cleared to at the start of a
        frame (renderer.BACKGROUND, the fluid view's too: one clear of the whole window
        is a fill, see Renderer.clear_window); a window that is undocked and floats
        over the fluid gets its background back.
        """
        def gui() -> None:
            if self._floating.get(title):
                imgui.set_next_window_bg_alpha(1.0)
            try:
                if imgui.begin(title, None)[0]:
                    draw(self)
                self._floating[title] = not imgui.is_window_docked()
            finally:
                imgui.end()
        return _guarded(self, gui)

    def _setup_style(self) -> None:
        hello_imgui.imgui_default_settings.setup_default_imgui_style()
        style = imgui.get_style()
        bg = style.color_(imgui.Col_.window_bg)
        style.set_color_(imgui.Col_.window_bg, imgui.ImVec4(bg.x, bg.y, bg.z, 0.0))

    def _before_exit(self) -> None:
        if self.recorder is not None:
            self.toggle_recording()  # finish the MP4

    # --- running ----------------------------------------------------------------------
    def runner_params(self) -> hello_imgui.RunnerParams:
        rp = hello_imgui.RunnerParams()
        c = self.controller
        rp.app_window_params.window_title = f"sphfluid view: {c.scene_name}"
        rp.app_window_params.window_geometry.size = tuple(self.options.window_size)
        rp.imgui_window_params.default_imgui_window_type = (
            hello_imgui.DefaultImGuiWindowType.provide_full_screen_dock_space)
        rp.imgui_window_params.show_menu_bar = False
        rp.imgui_window_params.show_status_bar = False
        rp.ini_disable = True
        rp.fps_idling.enable_idling = False
        vsync = self.options.vsync if self.options.vsync is not None else not self.options.benchmark_frames
        rp.fps_idling.vsync_to_monitor = bool(vsync)
        msaa = self.options.msaa if self.options.msaa is not None else (0 if software_gl_likely() else None)
        if msaa is not None:
            rp.renderer_backend_options.open_gl_options.anti_aliasing_samples = int(msaa)

        left = hello_imgui.DockingSplit("MainDockSpace", "LeftSpace", imgui.Dir.left, 0.32)
        below = hello_imgui.DockingSplit("LeftSpace", "StatsSpace", imgui.Dir.down, 0.5)
        controls = hello_imgui.DockableWindow("Controls", "LeftSpace", self._window("Controls", panel.draw_controls),
                                              True, False)
        stats = hello_imgui.DockableWindow("Stats", "StatsSpace", self._window("Stats", panel.draw_stats), True, False)
        controls.call_begin_end = stats.call_begin_end = False
        rp.docking_params.docking_splits = [left, below]
        rp.docking_params.dockable_windows = [controls, stats]
        rp.docking_params.layout_condition = hello_imgui.DockingLayoutCondition.application_start

        rp.callbacks.post_init = self._post_init
        rp.callbacks.pre_new_frame = _guarded(self, self._pre_new_frame)
        rp.callbacks.show_gui = _guarded(self, self._show_gui)
        rp.callbacks.custom_background = _guarded(self, self._frame_begins)
        rp.callbacks.before_imgui_render = _guarded(self, self._compose)
        rp.callbacks.before_swap = _guarded(self, self._before_swap)
        rp.callbacks.setup_imgui_style = self._setup_style
        rp.callbacks.before_exit = self._before_exit
        return rp

    def run(self, register_tests: Callable[["ViewerApp"], None] | None = None,
            configure: Callable[[hello_imgui.RunnerParams], None] | None = None) -> int:
        """Open the window and run until it is closed (or q, or the frame limits)."""
        rp = self.runner_params()
        if register_tests is not None:
            rp.use_imgui_test_engine = True
            rp.callbacks.register_tests = lambda: register_tests(self)
        if configure is not None:
            configure(rp)
        immapp.run(rp, immapp.AddOnsParams(with_implot=True))
        if self.options.window_screenshot is not None:
            img = hello_imgui.final_app_window_screenshot()
            if img is not None and img.size:
                capture.save_png(img, Path(self.options.window_screenshot))
        if self.benchmark is not None:
            print(format_benchmark(self.benchmark, self.controller, self.options, self.max_fps, self.compositor))
        return self.exit_code


def _text_drawer(pos, rgba, text: str) -> Callable[[object], None]:
    def draw(dl) -> None:
        dl.add_text(imgui.ImVec2(*pos), imgui.get_color_u32(imgui.ImVec4(*rgba)), text)
    return draw


def _sensor_drawer(kind: str, px, name: str, rgba) -> Callable[[object], None]:
    def draw(dl) -> None:
        col = imgui.get_color_u32(imgui.ImVec4(*rgba))
        if kind == "probe":
            (x, y), = px
            dl.add_rect(imgui.ImVec2(x - 4, y - 4), imgui.ImVec2(x + 4, y + 4), col, rounding=0.0, thickness=2.0)
        else:
            (x0, y0), (x1, y1) = px
            dl.add_line(imgui.ImVec2(x0, y0), imgui.ImVec2(x1, y1), col, 2.0)
            x, y = x0, y0
        dl.add_text(imgui.ImVec2(x + 6, y + 4), col, name)
    return draw


def _circle_drawer(center, radius: float, rgba) -> Callable[[object], None]:
    def draw(dl) -> None:
        dl.add_circle(imgui.ImVec2(*center), radius, imgui.get_color_u32(imgui.ImVec4(*rgba)), 48, 1.5)
    return draw


def format_benchmark(summary: dict, controller: ViewerController, options: ViewerOptions,
                     max_fps: float = 0.0, compositor: Compositor | None = None) -> str:
    """The ``--benchmark-frames`` report: frame, simulation, drawing and idle time, median and p95.

    The frame time is the wall time between frame starts; simulation is the time in
    ``sim.step()``; idle is the frame pacing's wait (``--max-fps``); drawing is the rest
    (panels, ImGui, particles, the swap). The shares are of the summed frame time, and
    of the busy time (simulation + drawing), so a paced run cannot flatter the drawing.
    """
    s = summary
    c = controller
    paced = f"paced at {max_fps:g} fps" if max_fps > 0 else "unpaced"
    lines = [
        (f"sphfluid view benchmark: {c.scene_name} {c.dim}D, {c.sim.state.n} particles, solver {c.solver_name}, "
         f"{c.substeps} substep(s)/frame, {s['frames']} frames (after {BENCHMARK_WARMUP_FRAMES} warm-up), {paced}"),
        (f"  frame       median {s['frame_median_ms']:7.2f} ms   p95 {s['frame_p95_ms']:7.2f} ms   "
         f"-> {s['fps_median']:.1f} fps (mean {s['fps_mean']:.1f})"),
        f"  simulation  median {s['sim_median_ms']:7.2f} ms   p95 {s['sim_p95_ms']:7.2f} ms",
        (f"  drawing     median {s['draw_median_ms']:7.2f} ms   p95 {s['draw_p95_ms']:7.2f} ms   "
         f"({100 * s['draw_share']:.0f} % of frame time, {100 * s['draw_share_busy']:.0f} % of simulation + drawing)"),
        f"  idle        median {s['idle_median_ms']:7.2f} ms   (frame pacing)",
        f"    of which particle pass (CPU side: splat or upload, GL calls) median {s['particles_median_ms']:.2f} ms",
    ]
    if "cpu_draw_ms" in s:
        lines.append(f"  CPU per frame (this process's threads): simulation {s['cpu_sim_ms']:.2f} ms, "
                     f"drawing {s['cpu_draw_ms']:.2f} ms, other {s['cpu_other_ms']:.2f} ms; "
                     f"load average {os.getloadavg()[0]:.2f}")
    if compositor is not None:
        state = "on" if compositor.enabled else "off"
        lines.append(f"    frames that kept last frame's pixels (panels untouched, or one drawn again alone): "
                     f"{100 * s['kept_fraction']:.0f} % (keeping {state}; the others were drawn in full)")
    if c.error:
        lines.append(f"  WARNING: the simulation stopped at step {c.sim.step_count}, so the figures above lack it: "
                     f"{c.error}")
    return "\n".join(lines)


def run_viewer(scene: str = _scenes.DEFAULT_SCENE, dim: int | None = None, solver: str | None = None,
               sets: list[str] | None = None, benchmark_frames: int = 0, substeps: int = DEFAULT_SUBSTEPS,
               **options) -> int:
    """Open the viewer (blocking); returns the exit code. See :class:`ViewerOptions` for ``options``."""
    opts = ViewerOptions(scene=scene, dim=dim, solver=solver, sets=list(sets or []),
                         benchmark_frames=benchmark_frames, substeps=substeps, **options)
    return ViewerApp(opts).run()

