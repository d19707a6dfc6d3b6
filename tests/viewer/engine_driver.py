"""Drive the real viewer window with the Dear ImGui Test Engine and write the results as JSON.

    python tests/viewer/engine_driver.py RESULTS.json OUTPUT_DIR [TEST ...]

Each test below is registered with the engine (hello_imgui ``callbacks.register_tests``,
``runner_params.use_imgui_test_engine = True``), clicks and drags like a person through
``ctx`` and checks the simulation's state through ``app.controller``. The engine runs a
test's function on its own coroutine, one frame per ``ctx.yield_()``. A check that fails
is recorded (the test goes on, so one run reports everything); an engine error (an item
not found) marks the test's status. test_window.py runs this in a subprocess, so a crash
of the window cannot take pytest down with it, and asserts on each entry.

Only the standard library and sphfluid are imported at module level: pytest imports
TEST_NAMES from here even where imgui-bundle is missing (and then skips).
"""

from __future__ import annotations

import json
import sys
import traceback
from pathlib import Path

import numpy as np

TESTS: dict[str, object] = {}


def engine_test(fn):
    TESTS[fn.__name__] = fn
    return fn


class Checks:
    def __init__(self):
        self.failures: list[str] = []
        self.notes: list[str] = []

    def __call__(self, cond, message: str) -> bool:
        if not cond:
            self.failures.append(message)
        return bool(cond)

    def note(self, message: str) -> None:
        self.notes.append(message)


# --- helpers ---------------------------------------------------------------------------
def fresh(ctx, app, substeps: int = 4) -> None:
    """Scene defaults, paused, freshly built particles, camera fitted."""
    c = app.controller
    ctx.set_ref("//Controls")
    if c.dim != 2 or c.scene_name != "dam-break":
        c.switch_scene("dam-break", 2)
    ctx.item_click("Pause")
    ctx.item_click("Defaults")
    c.substeps = substeps
    app.fit_camera()
    ctx.yield_(2)


def run_frames(ctx, frames: int) -> None:
    ctx.item_click("//Controls/Run")
    ctx.yield_(frames)
    ctx.item_click("//Controls/Pause")


def screen_of(app, world) -> tuple[float, float]:
    px = app.camera.world_to_screen(np.asarray(world, float))
    return app.view_origin[0] + float(px[0]), app.view_origin[1] + float(px[1])


def positions_by_id(sim) -> np.ndarray:
    return sim.state.x[np.argsort(sim.state.id, kind="stable")].copy()


# --- the tests -------------------------------------------------------------------------
@engine_test
def pause_step_reset(ctx, app, check):
    from imgui_bundle import imgui

    c = app.controller
    fresh(ctx, app)
    x0 = positions_by_id(c.sim)
    check(c.paused, "Pause button: the controller is paused")
    s0 = c.sim.step_count
    ctx.yield_(5)
    check(c.sim.step_count == s0, f"no steps while paused ({s0} -> {c.sim.step_count})")
    ctx.item_click("//Controls/Step")
    check(c.sim.step_count == s0 + 1, f"Step advances exactly one step ({s0} -> {c.sim.step_count})")
    ctx.item_click("//Controls/Run")
    ctx.yield_(5)
    check(not c.paused and c.sim.step_count >= s0 + 1 + 4 * 4,
          f"Run advances substeps (4) each frame: step {c.sim.step_count}")
    ctx.item_click("//Controls/Pause")
    moved = float(np.abs(positions_by_id(c.sim) - x0).max())
    check(moved > 1e-5, f"the fluid moved while running (max displacement {moved:g} m)")
    ctx.item_click("//Controls/Reset")
    check(c.sim.step_count == 0 and c.sim.time == 0.0, f"Reset: step {c.sim.step_count}, t {c.sim.time}")
    check(np.allclose(positions_by_id(c.sim), x0), "Reset rebuilds the initial particles")
    check(c.paused, "Reset keeps a pause the user chose")
    # the keys: space toggles, s steps, r resets
    ctx.key_press(imgui.Key.space)
    ctx.yield_(3)
    check(not c.paused and c.sim.step_count > 0, "space resumes")
    ctx.key_press(imgui.Key.space)
    check(c.paused, "space pauses")
    n = c.sim.step_count
    ctx.key_press(imgui.Key.s)
    check(c.sim.step_count == n + 1, "s steps once")
    ctx.key_press(imgui.Key.r)
    check(c.sim.step_count == 0, "r resets")


@engine_test
def gravity_and_viscosity_sliders(ctx, app, check):
    c = app.controller
    fresh(ctx, app, substeps=10)
    ctx.set_ref("//Controls")
    ctx.item_input_value("viscosity", 2.5)
    check(c.sim.params.viscosity == 2.5, f"viscosity slider -> params.viscosity = {c.sim.params.viscosity}")
    ctx.item_input_value("gravity y", -4.0)
    check(tuple(c.sim.params.gravity) == (0.0, -4.0), f"gravity y slider -> gravity = {c.sim.params.gravity}")

    def centroid_drop(frames=12):
        ctx.item_click("//Controls/Reset")
        y0 = float(c.sim.state.x[:, 1].mean())
        run_frames(ctx, frames)
        return y0 - float(c.sim.state.x[:, 1].mean()), c.sim.step_count

    ctx.item_input_value("gravity y", -9.81)
    check(tuple(c.sim.params.gravity) == (0.0, -9.81), f"gravity y slider -> gravity = {c.sim.params.gravity}")
    drop_g, steps_g = centroid_drop()
    ctx.item_input_value("gravity y", 0.0)
    check(tuple(c.sim.params.gravity) == (0.0, 0.0), f"gravity y slider to 0 -> {c.sim.params.gravity}")
    drop_0, steps_0 = centroid_drop()
    check.note(f"centroid drop with g=-9.81: {drop_g:.3g} m in {steps_g} steps; g=0: {drop_0:.3g} m in "
               f"{steps_0} steps")
    check(drop_g > 1e-3, f"the fluid falls under gravity (centroid drop {drop_g:.3g} m)")
    check(abs(drop_0) < 0.1 * drop_g, f"zero gravity stops the fall (drop {drop_0:.3g} m vs {drop_g:.3g} m)")

    ctx.item_input_value("gravity y", -9.81)
    ctx.item_input_value("viscosity", 0.5)
    drop_lo, _ = centroid_drop(20)
    ke_lo = c.sim.state.kinetic_energy()
    ctx.item_input_value("viscosity", 120.0)
    check(c.sim.params.viscosity == 120.0, f"viscosity slider -> {c.sim.params.viscosity}")
    drop_hi, _ = centroid_drop(20)
    ke_hi = c.sim.state.kinetic_energy()
    check.note(f"kinetic energy after 200 steps: mu=0.5: {ke_lo:.4g} J, mu=120: {ke_hi:.4g} J")
    check(c.error is None, f"no instability at mu = 120: {c.error}")
    check(ke_hi < 0.9 * ke_lo, f"viscosity damps the collapse (KE {ke_hi:.4g} vs {ke_lo:.4g})")


@engine_test
def kept_frames_match_full_frames_and_panels_respond(ctx, app, check):
    """On software GL a frame keeps the last frame's panels (compositor.py): the picture must be
    the one a full redraw gives, and a slider in a kept panel must still work and show its value."""
    from imgui_bundle import imgui

    c = app.controller
    fresh(ctx, app)
    comp = app.compositor
    # the mouse off the widgets (a tooltip over the fluid view makes every frame a full one);
    # the panel figures and the colour range held, so the overlay's text stays the same
    x0, y0 = app.view_origin
    w, h = app.view_size
    ctx.mouse_move_to_pos(imgui.ImVec2(x0 + 0.75 * w, y0 + 0.2 * h))
    period, auto = c.figures.period, c.display.auto_range
    c.figures.period, c.display.auto_range = 1e9, False
    try:
        _kept_frames_checks(ctx, app, check, comp, x0, y0, w, h)
    finally:
        c.figures.period, c.display.auto_range = period, auto


def _kept_frames_checks(ctx, app, check, comp, x0, y0, w, h):
    from imgui_bundle import imgui

    c = app.controller
    ctx.yield_(6)
    if not check(comp is not None and comp.enabled, "software GL: the last frame's pixels survive the swap"):
        return
    kept0 = comp.frames_kept
    ctx.yield_(10)
    check(comp.frames_kept - kept0 >= 8, f"a paused viewer keeps its panels ({comp.frames_kept - kept0} of 10)")

    def window(full: bool):
        if full:
            comp.invalidate()
        app.capture_window()   # the test runs at the end of a frame: the next frame is captured
        ctx.yield_(2)
        image = app.window_image
        if image is not None:  # the sentinel pixel (compositor.py) alternates by design: left out
            image = image.copy()
            image[-1, 0] = 0
        return image, app.window_image_plan

    kept, plan_k = window(False)
    full, plan_f = window(True)
    if not check(kept is not None and full is not None, "window captured"):
        return
    check(plan_k is not None and plan_k.keep_panels, f"the first capture kept the panels ({plan_k})")
    check(plan_f is not None and plan_f.full, f"the second was a full frame ({plan_f})")
    # the Controls and Stats windows and the fluid view with its overlay (title, colour bar,
    # the cursor circle and ImGui's own mouse cursor) must be the same pixels
    controls = imgui_rect(app, "Controls")
    same_controls = np.array_equal(crop(kept, controls), crop(full, controls))
    check(np.array_equal(crop(kept, imgui_rect(app, "Stats")), crop(full, imgui_rect(app, "Stats"))),
          "the kept Stats panel is pixel for pixel the fully drawn one")
    view = (x0, y0, w, h)
    same_view = np.array_equal(crop(kept, view), crop(full, view))
    check(same_controls, "the kept Controls panel is pixel for pixel the fully drawn one")
    check(same_view, "the kept fluid view is pixel for pixel the fully drawn one")
    # a step while paused refreshes the Stats figures at once: that window alone is drawn
    # again, in its cleared rectangle (its table settles its column widths over a frame or
    # two, each drawn so), and what is left on screen is what a full redraw gives
    c.step_once()
    plans = []
    for _ in range(5):
        ctx.yield_(1)
        plans.append(comp.last_plan)
    check(any(p is not None and p.redraw == ("Stats",) for p in plans) and not any(p is None or p.full for p in plans),
          f"only the Stats window is drawn again: {[(p.reason, p.redraw) for p in plans if p is not None]}")
    settled, _ = window(False)
    full2, _ = window(True)
    check(settled is not None and full2 is not None and np.array_equal(settled, full2),
          "the window after Stats was drawn again alone is pixel for pixel the fully drawn one")
    # a slider in the kept panel still answers, and its new value is drawn
    before = crop(full, controls)
    ctx.set_ref("//Controls")
    ctx.item_input_value("viscosity", 3.25)
    check(c.sim.params.viscosity == 3.25, f"the viscosity slider set {c.sim.params.viscosity}")
    ctx.mouse_move_to_pos(imgui.ImVec2(x0 + 0.75 * w, y0 + 0.2 * h))
    ctx.yield_(3)
    after, _ = window(False)
    check(not np.array_equal(crop(after, controls), before), "the panel shows the new value")
    again, plan = window(False)
    check(plan is not None and plan.keep_panels, f"and is kept again afterwards ({plan})")
    check(np.array_equal(crop(again, controls), crop(after, controls)), "showing the new value")


def imgui_rect(app, title: str) -> tuple[float, float, float, float]:
    from imgui_bundle import imgui

    for w in imgui.get_current_context().windows:
        if w.name == title:
            return w.pos.x, w.pos.y, w.size.x, w.size.y
    raise LookupError(title)


def crop(image: np.ndarray, rect) -> np.ndarray:
    x, y, w, h = (round(v) for v in rect)
    return image[y: y + h, x: x + w]


@engine_test
def mouse_push(ctx, app, check):
    from imgui_bundle import imgui

    c = app.controller
    fresh(ctx, app, substeps=5)
    ctx.set_ref("//Controls")
    ctx.item_input_value("gravity y", 0.0)  # nothing else moves the fluid
    ctx.item_click("Reset")
    radius = c.sim.params.interaction_radius
    target = np.array([0.2, 0.4])
    x0 = positions_by_id(c.sim)
    near = np.linalg.norm(x0 - target, axis=1) < radius
    check(near.sum() > 50, f"{near.sum()} particles start within R of the push point")
    ctx.item_click("Run")
    ctx.mouse_move_to_pos(imgui.ImVec2(*screen_of(app, target)))
    ctx.yield_(2)
    check(app.view_hovered, "the mouse is over the fluid view")
    ctx.mouse_down(0)
    ctx.yield_(3)
    check(c.interaction_sign == 1, f"left-drag pushes (sign {c.interaction_sign})")
    got = c.interaction_center
    check(got is not None and np.linalg.norm(got - target) < 0.01,
          f"the push point is under the cursor ({got} vs {target})")
    # drag through the fluid, a little way up and back
    for dy in (0.02, 0.0):
        ctx.mouse_move_to_pos(imgui.ImVec2(*screen_of(app, target + [0.0, dy])))
        ctx.yield_(4)
    ctx.yield_(12)
    ctx.mouse_up(0)
    ctx.yield_(1)
    check(c.interaction_sign == 0, "releasing the button stops the push")
    ctx.item_click("//Controls/Pause")
    x1 = positions_by_id(c.sim)
    r0 = np.linalg.norm(x0[near] - target, axis=1)
    r1 = np.linalg.norm(x1[near] - target, axis=1)
    check.note(f"mean distance from the push point: {r0.mean():.4f} -> {r1.mean():.4f} m "
               f"({(r1 > r0).mean():.0%} of {near.sum()} particles moved away)")
    check(r1.mean() > r0.mean() + 0.005, f"particles near the cursor moved away ({r0.mean():.4f} -> {r1.mean():.4f})")
    check((r1 > r0).mean() > 0.7, f"most particles near the cursor moved away ({(r1 > r0).mean():.0%})")
    far = np.linalg.norm(x0 - target, axis=1) > 3 * radius
    check(np.abs(x1[far] - x0[far]).max() < 0.05, "particles far from the cursor stayed roughly put")
    # shift+drag pulls
    ctx.item_click("//Controls/Run")
    ctx.mouse_move_to_pos(imgui.ImVec2(*screen_of(app, target)))
    ctx.key_down(imgui.Key.left_shift)
    ctx.mouse_down(0)
    ctx.yield_(3)
    check(c.interaction_sign == -1, f"shift+left-drag pulls (sign {c.interaction_sign})")
    ctx.mouse_up(0)
    ctx.key_up(imgui.Key.left_shift)
    ctx.item_click("//Controls/Pause")


@engine_test
def screenshot_shows_particles(ctx, app, check):
    from PIL import Image

    from sphfluid.viewer.renderer import BACKGROUND

    c = app.controller
    fresh(ctx, app)
    run_frames(ctx, 10)
    ctx.item_click("//Controls/Screenshot")
    ctx.yield_(2)
    path = app.last_screenshot
    if not check(path is not None and Path(path).exists(), f"Screenshot saved a PNG ({path})"):
        return
    img = np.asarray(Image.open(path).convert("RGB")).astype(int)
    w, h = app.view_size
    check(img.shape[:2] == (h, w), f"the PNG is the fluid view ({img.shape[1]}x{img.shape[0]} vs {w}x{h})")
    check(img.std() > 10, f"not blank (pixel std {img.std():.1f})")
    bg = np.array(BACKGROUND[:3]) * 255
    px = app.camera.world_to_screen(c.sim.state.x)
    inside = (px[:, 0] >= 0) & (px[:, 0] < w) & (px[:, 1] >= 0) & (px[:, 1] < h)
    pix = img[px[inside, 1].astype(int), px[inside, 0].astype(int)]
    coloured = np.abs(pix - bg).sum(axis=1) > 40
    check(inside.mean() > 0.99, f"every particle is in view ({inside.mean():.1%})")
    check(coloured.mean() > 0.95, f"coloured pixels where the fluid is ({coloured.mean():.1%} of particle centres)")
    check(float((pix[:, 2] > pix[:, 0]).mean()) > 0.9, "the water is blue (the speed colour map)")
    empty = img[int(0.2 * h): int(0.3 * h), int(0.7 * w): int(0.8 * w)]  # upper right of the tank: air
    check(np.abs(empty - bg).sum(axis=2).mean() < 10, "background where there is no fluid")
    check.note(f"screenshot {path}: {coloured.mean():.1%} of {inside.sum()} particle pixels coloured")


@engine_test
def record_mp4(ctx, app, check):
    import imageio_ffmpeg

    c = app.controller
    fresh(ctx, app)
    ctx.item_click("//Controls/Run")
    ctx.item_click("//Controls/Record MP4")
    check(app.recorder is not None, f"Record starts a recording ({c.notice})")
    ctx.yield_(15)
    frames = app.recorder.frames if app.recorder else 0
    path = app.recorder.path if app.recorder else None
    ctx.item_click("//Controls/Stop")
    ctx.item_click("//Controls/Pause")
    check(app.recorder is None, "Stop ends it")
    check(frames >= 15, f"one video frame per viewer frame ({frames})")
    if not check(path is not None and path.exists() and path.stat().st_size > 1000, f"an MP4 was written ({path})"):
        return
    reader = imageio_ffmpeg.read_frames(str(path))
    meta = next(reader)
    count = sum(1 for _ in reader)
    w, h = app.view_size
    check(tuple(meta["size"]) == (w - w % 2, h - h % 2), f"video size {meta['size']} is the view's ({w}x{h})")
    check(count >= frames - 1, f"the video has the frames ({count} of {frames})")


@engine_test
def extreme_values_guard(ctx, app, check):
    c = app.controller
    for name, value, expect in (("pressure_constant", 1e8, "pressure_constant"),
                                ("viscosity", 1e4, "viscosity"),
                                ("time_step", 1e-2, "time_step")):
        fresh(ctx, app)
        before = c.sim.params[name]
        ctx.set_ref("//Controls")
        ctx.item_input_value(name, value)
        check(c.sim.params[name] == value, f"{name} slider -> {c.sim.params[name]}")
        ctx.item_click("Run")
        ctx.yield_(6)
        check(c.error is not None and expect in c.error, f"{name} = {value:g}: the guard names {expect}: {c.error}")
        check(c.paused, f"{name} = {value:g}: the viewer paused")
        check(app.shown_error == c.error, "the panel shows the guard's message")
        ctx.item_click("Reset")
        ctx.yield_(6)
        check(c.error is None, f"Reset clears the message ({c.error})")
        check(c.sim.params[name] == before, f"Reset puts {name} back to {before} (now {c.sim.params[name]})")
        check(not c.paused and c.sim.step_count > 0, "Reset recovers: the simulation runs again")
        check(np.isfinite(c.sim.state.x).all(), "the state is finite")
    # no pressure at all and huge gravity: the window survives whatever the physics does
    for name, value in (("pressure_constant", 0.0), ("gravity y", -1000.0)):
        fresh(ctx, app, substeps=10)
        ctx.set_ref("//Controls")
        ctx.item_input_value(name, value)
        ctx.item_click("Run")
        ctx.yield_(20)
        check(np.isfinite(c.sim.state.x).all(), f"{name} = {value:g}: the state stays finite")
        check.note(f"{name} = {value:g}: after {c.sim.step_count} steps, error: {c.error}")
        ctx.item_click("Reset")
        ctx.item_click("Defaults")


@engine_test
def rebuild_scene_solver_dimension(ctx, app, check):
    c = app.controller
    fresh(ctx, app)
    ctx.set_ref("//Controls")
    n0 = c.sim.state.n
    ctx.item_input_value("particle_spacing", 0.012)
    check(c.sim.state.n == n0 and c.pending.get("particle_spacing") == 0.012,
          f"particle_spacing waits for Reset (pending {c.pending})")
    ctx.item_click("Reset")
    n1 = c.sim.state.n
    check(abs(n1 / n0 - (0.008 / 0.012) ** 2) < 0.15, f"Reset applies it: {n0} -> {n1} particles")
    ctx.combo_click("scene/obstacles")
    check(c.scene_name == "obstacles" and c.sim.geometry.n_polytopes + len(c.sim.geometry.spheres) > 0,
          f"scene combo -> {c.scene_name}")
    import sphfluid

    solver = c.solver_name
    for other in sphfluid.solvers.names():
        ctx.combo_click(f"solver/{other}")
        check(c.solver_name == other, f"solver combo -> {c.solver_name} (wanted {other})")
        ctx.yield_(1)
        names = [p.name for p in sphfluid.params.for_solver(other)]
        check(app.shown_parameters == names, f"the panel lists {other}'s parameters: {app.shown_parameters}")
        check(ctx.item_exists("viscosity") and ctx.item_exists("gravity y"), "their widgets exist")
        ctx.item_click("Step")
        check(c.sim.step_count == 1 or c.error is not None, f"{other} steps (or the guard says why): {c.error}")
        ctx.item_click("Reset")
    ctx.combo_click(f"solver/{solver}")
    check(c.solver_name == solver, "solver combo back")
    ctx.item_click("3D")
    ctx.yield_(3)
    check(c.dim == 3 and c.sim.state.x.shape[1] == 3, f"3D toggle -> {c.dim}D, {c.sim.state.n} particles")
    check(app.camera.dim == 3, "the camera follows to 3D")
    ctx.item_click("Run")
    ctx.yield_(3)
    ctx.item_click("Pause")
    check(c.sim.step_count > 0 and c.error is None, f"3D runs ({c.sim.step_count} steps, error {c.error})")
    ctx.item_click("2D")
    ctx.yield_(2)
    check(c.dim == 2 and app.camera.dim == 2, "back to 2D")
    ctx.combo_click("scene/dam-break")
    check(c.scene_name == "dam-break", "back to dam-break")


@engine_test
def every_scene_in_2d_and_3d(ctx, app, check):
    from sphfluid import scenes

    c = app.controller
    fresh(ctx, app)
    ctx.set_ref("//Controls")
    for dim in (2, 3):
        ctx.item_click(f"{dim}D")
        for name in scenes.names():
            ctx.combo_click(f"scene/{name}")
            check(c.scene_name == name and c.dim == dim, f"scene combo -> {c.scene_name} {c.dim}D")
            ctx.item_click("Step")
            ctx.item_click("Step")
            ctx.yield_(2)
            check(c.sim.step_count == 2 and c.error is None, f"{name} {dim}D steps: {c.error}")
            w, h = app.view_size
            check(w > 100 and h > 100, f"{name} {dim}D: the view is {w}x{h}")
    ctx.item_click("2D")
    ctx.combo_click("scene/dam-break")
    check(app.internal_errors == 0, f"{app.internal_errors} Python errors in frame callbacks")


TEST_NAMES = list(TESTS)


# --- running ---------------------------------------------------------------------------
def main(argv: list[str]) -> int:
    from imgui_bundle import hello_imgui, imgui

    from sphfluid.viewer.app import ViewerApp, ViewerOptions

    out_path, output_dir = Path(argv[0]), Path(argv[1])
    names = argv[2:] or TEST_NAMES
    results: dict[str, dict] = {}
    registered: dict[str, object] = {}
    te = imgui.test_engine

    # the thesis' solver: the UI cases below drive its sliders (pressure_constant, the fixed time_step);
    # the solver combo case switches through every solver, and test_window.py runs the default (dfsph)
    opts = ViewerOptions(scene="dam-break", dim=2, solver="muller2003", substeps=4, output_dir=output_dir,
                         window_size=(1280, 800))
    app = ViewerApp(opts)

    def register(app_):
        engine = hello_imgui.get_imgui_test_engine()
        io = te.get_io(engine)
        io.config_run_speed = te.TestRunSpeed.fast
        io.config_log_to_tty = True
        for name in names:
            fn = TESTS[name]
            test = te.register_test(engine, "viewer", name)
            checks = Checks()
            results[name] = {"failures": checks.failures, "notes": checks.notes, "status": "not run"}

            def body(ctx, fn=fn, checks=checks, name=name):
                errors_before = app_.internal_errors
                try:
                    fn(ctx, app_, checks)
                except Exception:
                    checks.failures.append("exception:\n" + traceback.format_exc())
                if app_.internal_errors != errors_before:
                    checks.failures.append(f"{app_.internal_errors - errors_before} Python errors in frame callbacks "
                                           f"(tracebacks on stderr); last notice: {app_.controller.notice}")
                results[name]["engine_error"] = bool(ctx.is_error())

            test.test_func = body
            registered[name] = test
            te.queue_test(engine, test)

    def finish_when_done():
        engine = hello_imgui.get_imgui_test_engine()
        if registered and te.is_test_queue_empty(engine) and all(
                t.output.status not in (te.TestStatus.queued, te.TestStatus.running, te.TestStatus.unknown)
                for t in registered.values()):
            for name, t in registered.items():
                results[name]["status"] = t.output.status.name
                results[name]["log"] = t.output.log.get_text()[-4000:]
            hello_imgui.get_runner_params().app_shall_exit = True

    def configure(rp):
        draw = rp.callbacks.before_imgui_render  # the viewer draws the fluid there: chain, do not replace

        def before_imgui_render():
            finish_when_done()
            draw()

        rp.callbacks.before_imgui_render = before_imgui_render

    app.run(register_tests=register, configure=configure)
    out_path.write_text(json.dumps(results, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
