"""The cheap-drawing machinery without a window: the CPU disc splatter, the compositor's
tile bookkeeping and sentinel, the frame clock's idle time, the throttled panel figures."""

from __future__ import annotations

import numpy as np
import pytest

import sphfluid
from sphfluid.viewer.compositor import Compositor, mark_tiles
from sphfluid.viewer.controller import (
    PANEL_REFRESH_HZ,
    CpuMeter,
    FrameClock,
    PanelFigures,
    ViewerController,
)
from sphfluid.viewer.splat import (
    RIM_DARKENING,
    DiscSplatter,
    splat_discs,
    tile_grid,
)

LUT = np.linspace(0.0, 1.0, 256 * 3, dtype=np.float32).reshape(256, 3)


def _decode(pixel: int) -> np.ndarray:
    return np.array([pixel & 0xFF, (pixel >> 8) & 0xFF, (pixel >> 16) & 0xFF, pixel >> 24])


def _splat(x, values, w=64, h=48, radius=3.0, center=(0.0, 0.0), ppm=10.0, rng=(0.0, 1.0)):
    s = DiscSplatter(w, h)
    s.draw(np.asarray(x, float), np.asarray(values, np.float32), rng, LUT, center, ppm, radius)
    return s


def test_disc_covers_the_pixels_whose_centres_lie_within_the_radius():
    # a particle at world (0.73, -0.41) m, 10 px/m, image centre at world 0: pixel (32 + 7.3, 24 - 4.1)
    s = _splat([[0.73, -0.41]], [0.5], radius=3.3)
    px, py = 32 + 7.3, 24 - 4.1
    yy, xx = np.mgrid[0:48, 0:64]
    expected = (xx + 0.5 - px) ** 2 + (yy + 0.5 - py) ** 2 <= 3.3 ** 2  # row 0 is the bottom row
    np.testing.assert_array_equal(s.image != 0, expected)
    # and that is a disc's area: the lattice count differs from pi r^2 by less than the rim band
    assert abs(expected.sum() - np.pi * 3.3 ** 2) < np.pi * 3.3


def test_disc_colour_is_the_shaders_lookup_darkened_towards_the_rim():
    s = _splat([[0.05, 0.05]], [0.25], radius=6.0)  # the centre at pixel (32.5, 24.5): a pixel centre
    t = 0.25
    u = t * 256 - 0.5                                # the shader's linearly filtered 256-texel row
    k0 = int(u)
    f = u - k0
    rgb = LUT[k0] * (1 - f) + LUT[k0 + 1] * f
    np.testing.assert_array_equal(_decode(int(s.image[24, 32])), [*np.floor(rgb * 255 + 0.5), 255])
    # five pixels out: r^2 / R^2 = 25 / 36
    rim = np.floor(rgb * (1 - RIM_DARKENING * 25 / 36) * 255 + 0.5)
    np.testing.assert_array_equal(_decode(int(s.image[24, 37]))[:3], rim)


def test_later_particles_cover_earlier_ones_and_nonfinite_ones_are_skipped():
    s = _splat([[0.0, 0.0], [0.0, 0.0], [np.nan, 0.0], [np.inf, 1.0]], [0.0, 1.0, 0.5, 0.5], radius=3.0)
    top = _decode(int(s.image[24, 32]))
    # the second particle (value 1: the table's last entry) at pixel (32, 24); the centre of
    # pixel (32, 24) lies half a pixel off in x and y: r^2 = 0.5
    expected = np.floor(LUT[255] * (1 - RIM_DARKENING * 0.5 / 9.0) * 255 + 0.5)
    np.testing.assert_array_equal(top[:3], expected)
    assert (s.image != 0).sum() < 2 * np.pi * 9, "the NaN and inf particles drew nothing"


def test_particles_off_the_image_are_clipped():
    s = _splat([[-100.0, 0.0], [0.0, 100.0], [3.1, 0.0]], [0.5, 0.5, 0.5], radius=3.0)
    # only the third, cut by the right edge (its centre at pixel 63.5 + 0.5)
    assert (s.image != 0).sum() > 0 and (s.image[:, :58] == 0).all()


def test_tiles_mark_what_was_drawn_and_are_cleared_next_time():
    s = DiscSplatter(100, 70)
    assert s.tiles.shape == tile_grid(100, 70) == (3, 4)
    s.draw(np.array([[0.0, 0.0]]), np.array([0.5], np.float32), (0, 1), LUT, (0.0, 0.0), 10.0, 2.0)
    # the disc at pixel (50, 35): tile column 1, row 1
    assert s.tiles.sum() == 1 and s.tiles[1, 1] == 1 and (s.dirty == s.tiles).all()
    s.draw(np.array([[-4.0, -3.0]]), np.array([0.5], np.float32), (0, 1), LUT, (0.0, 0.0), 10.0, 2.0,
           repaint=np.zeros_like(s.tiles))
    assert s.tiles[0, 0] == 1 and s.tiles[1, 1] == 0
    assert (s.image[32:64, 32:64] == 0).all(), "the old disc's tile was cleared"
    # the view still held the old picture: the old tile is drawn (as background) and the new one
    assert s.dirty[1, 1] == 1 and s.dirty[0, 0] == 1 and s.dirty.sum() == 2
    runs = s.runs()
    assert sorted(runs) == [(0, 0, 32, 32), (32, 32, 32, 32)]


def test_runs_cover_exactly_the_dirty_tiles_and_clip_at_the_edges():
    s = DiscSplatter(100, 70)
    s.dirty[:] = 0
    s.dirty[0, 1:4] = 1
    s.dirty[2, 0] = 1
    s.dirty[2, 3] = 1
    assert s.runs() == [(32, 0, 68, 32), (0, 64, 32, 6), (96, 64, 4, 6)]
    assert s.bands() == [(0, 32), (64, 70)]


def test_redraw_reuses_the_image():
    s = _splat([[0.0, 0.0]], [0.5])
    before = s.image.copy()
    repaint = np.zeros_like(s.tiles)
    repaint[0, 0] = 1
    s.redraw(repaint)
    np.testing.assert_array_equal(s.image, before)
    assert (s.dirty == repaint).all()
    s.redraw(None)
    assert (s.dirty == s.tiles).all()


def test_splat_kernel_counts_occupied_tiles():
    img = np.zeros((64, 64), np.uint32)
    tiles = np.zeros((2, 2), np.uint8)
    # a disc straddling the centre touches all four tiles
    n = splat_discs(img, tiles, np.array([[0.0, 0.0]]), np.array([0.5], np.float32), 0.0, 1.0, LUT, 0.0, 0.0,
                    1.0, 4.0)
    assert n == 4 and tiles.all()


def test_mark_tiles_maps_imgui_boxes_to_tiles_from_the_bottom():
    # a view at (100, 50) ImGui pixels, 128 x 96, framebuffer scale 1: tiles 3 rows x 4 columns
    mask = np.zeros((3, 4), np.uint8)
    # a box at the view's top-left corner (y down), inside one tile
    assert mark_tiles(mask, np.array([[105.0, 55.0, 110.0, 60.0]]), (100, 50, 128, 96))
    assert mask[2, 0] == 1 and mask.sum() == 1       # the top row is the last row of tiles
    mask[:] = 0
    # a big box over the bottom-right: filled tile by tile
    mark_tiles(mask, np.array([[170.0, 90.0, 228.0, 146.0]]), (100, 50, 128, 96))
    assert mask[:2, 2:].all() and mask.sum() == 4
    mask[:] = 0
    # outside the view: nothing
    assert not mark_tiles(mask, np.array([[0.0, 0.0, 90.0, 40.0]]), (100, 50, 128, 96))
    assert mask.sum() == 0
    # HiDPI: 2 framebuffer pixels per ImGui pixel, so 6 x 8 tiles; the same top-left box
    mask = np.zeros((6, 8), np.uint8)
    mark_tiles(mask, np.array([[105.0, 55.0, 110.0, 60.0]]), (100, 50, 128, 96), scale=2.0)
    assert mask[5, 0] == 1 and mask.sum() == 1


def test_sentinel_decides_whether_pixels_were_kept_and_gives_up_on_a_driver_that_does_not():
    comp = Compositor(enabled=True)
    bg = (0.075, 0.085, 0.105, 1.0)
    a, b = comp.sentinel_color(0, bg), comp.sentinel_color(1, bg)
    assert a != b and a[:2] == b[:2] and abs(a[2] - b[2]) == 1   # one step of blue apart
    assert not comp.sentinel_read(a), "nothing written yet"
    comp.sentinel_written(a)
    assert comp.sentinel_read(a)
    for frame in range(5):                  # a driver that hands back another buffer each frame
        comp.sentinel_written(comp.sentinel_color(frame, bg))
        comp.sentinel_read(comp.sentinel_color(frame + 1, bg))
    assert not comp.enabled


def test_frame_clock_keeps_pacing_idle_out_of_the_drawing_time():
    clock = FrameClock()
    t = 0.0
    for i in range(30):
        clock.add_idle(0.020 if i else 0.0)  # the wait before this frame belongs to the last one
        clock.frame_started(t)
        clock.add_sim(0.004, 1, 0.004)
        clock.mark_kept(i % 3 != 0)
        t += 0.0333
    s = clock.summary(skip=5)
    assert s["frame_median_ms"] == pytest.approx(33.3, abs=0.01)
    assert s["idle_median_ms"] == pytest.approx(20.0)
    assert s["draw_median_ms"] == pytest.approx(33.3 - 20.0 - 4.0, abs=0.01)
    assert s["draw_share"] == pytest.approx(9.3 / 33.3, abs=1e-3)
    assert s["draw_share_busy"] == pytest.approx(9.3 / 13.3, abs=1e-3)
    assert s["kept_fraction"] == pytest.approx(16 / 24)


def test_panel_figures_refresh_a_few_times_a_second_and_at_once_on_a_step():
    sim = sphfluid.Simulation.from_scene("dam-break", dim=2, particle_spacing=0.04)
    c = ViewerController(sim, "dam-break", substeps=1)
    fig = PanelFigures()
    first = fig.get(c, now=0.0)["step"]
    c.advance()
    assert fig.get(c, now=0.5 / PANEL_REFRESH_HZ)["step"] == first, "held between refreshes"
    assert fig.get(c, now=1.01 / PANEL_REFRESH_HZ)["step"] == first + 1
    c.pause()
    c.step_once()
    assert fig.get(c, now=1.02 / PANEL_REFRESH_HZ)["step"] == first + 2, "a step while paused shows at once"
    values = fig.get(c, now=10.0)
    assert values["plot_time"].flags["C_CONTIGUOUS"] and values["plot_time"].dtype == np.float64


def test_cpu_meter_splits_solver_and_other_threads():
    meter = CpuMeter()
    if not meter.available:
        pytest.skip("no /proc on this system: the benchmark prints wall-clock figures only")
    sim = sphfluid.Simulation.from_scene("dam-break", dim=2, particle_spacing=0.01)  # enough for the workers
    c = ViewerController(sim, "dam-break", substeps=5)
    meter.start(c.clock)
    for _ in range(20):
        c.advance()
        # "drawing": main-thread work outside sim.step(), ~10 ms a frame: /proc counts CPU in clock ticks
        # (10 ms at the usual 100 Hz), so ~1 ms a frame (20 000 squares) could round to nothing
        sum(i * i for i in range(200_000))
    out = meter.stop(c.clock, 20)
    assert out["cpu_sim_ms"] > 0 and out["cpu_draw_ms"] > 0
    assert c.clock.sim_main_cpu > 0


def _keeper_setup():
    from sphfluid.viewer.overlay import OverlayItem, OverlayKeeper

    grid = (4, 6)

    def tiles_of(boxes):  # boxes in tile units here: (c0, r0, c1, r1) inclusive
        m = np.zeros(grid, np.uint8)
        for c0, r0, c1, r1 in boxes:
            m[int(r0): int(r1) + 1, int(c0): int(c1) + 1] = 1
        return m

    def item(key, box, always=False):
        return OverlayItem(key=(key,), boxes=(box,), draw=None, always=always)

    return OverlayKeeper(), tiles_of, item, grid


def test_overlay_items_are_drawn_again_only_when_they_must_be():
    keeper, tiles_of, item, grid = _keeper_setup()
    none = np.zeros(grid, np.uint8)
    items = {"title": item("t=0", (0, 3, 2, 3)), "bar": item("0..1", (0, 0, 1, 0))}
    drawn, repaint = keeper.frame(items, tiles_of, None)          # a full frame draws everything
    assert drawn == ["title", "bar"] and repaint is None
    drawn, repaint = keeper.frame(items, tiles_of, none)          # nothing changed: nothing drawn
    assert drawn == [] and not repaint.any()
    items["title"] = item("t=1", (0, 3, 3, 3))                    # new text, a tile wider
    drawn, repaint = keeper.frame(items, tiles_of, none)
    assert drawn == ["title"] and repaint[3, :4].all() and repaint.sum() == 4
    moved = none.copy()
    moved[0, 1] = 1                                               # particles moved under the bar
    drawn, repaint = keeper.frame(items, tiles_of, moved)
    assert drawn == ["bar"] and repaint[0, :2].all() and repaint.sum() == 2


def test_overlay_redraws_what_a_repaint_would_erase_and_erases_what_is_gone():
    keeper, tiles_of, item, grid = _keeper_setup()
    none = np.zeros(grid, np.uint8)
    items = {"a": item(1, (0, 0, 1, 1)), "b": item(2, (1, 1, 2, 2)), "c": item(3, (4, 3, 5, 3))}
    keeper.frame(items, tiles_of, None)
    items["a"] = item(10, (0, 0, 1, 1))        # a changes; b shares tile (1, 1) with it
    drawn, repaint = keeper.frame(items, tiles_of, none)
    assert sorted(drawn) == ["a", "b"] and not repaint[3, 4:].any(), "c stays as it is"
    del items["b"]                              # b goes: its tiles are repainted, a under them drawn
    drawn, repaint = keeper.frame(items, tiles_of, none)
    assert repaint[2, 2] and drawn == ["a"]
    items["cursor"] = item(0, (5, 0, 5, 0), always=True)    # ImGui draws it every frame
    for _ in range(2):
        drawn, repaint = keeper.frame(items, tiles_of, none)
        assert "cursor" in drawn and repaint[0, 5]
    drawn, _ = keeper.frame(items, tiles_of, none, force=True)  # a screenshot: all on clean pixels
    assert sorted(drawn) == ["a", "c", "cursor"]
