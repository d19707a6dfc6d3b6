"""The particle picture drawn on the CPU (splat.py) against GL point sprites (2D discs, 3D
depth-tested spheres), and the partial repaint a kept frame does against a full redraw
(headless OpenGL, EGL)."""

from __future__ import annotations

import numpy as np
import pytest

import sphfluid
from sphfluid.viewer.camera import Camera2D, Camera3D
from sphfluid.viewer.controller import ViewerController
from sphfluid.viewer.splat import LIGHT, SphereSplatter

FB = (420, 300)            # the framebuffer
RECT = (30, 10, 360, 270)  # the fluid view in it: x, y from the bottom-left, w, h


@pytest.fixture
def obstacles():
    sim = sphfluid.Simulation.from_scene("obstacles", dim=2, particle_spacing=0.012)
    c = ViewerController(sim, "obstacles", substeps=10)
    for _ in range(3):       # speeds differ, so colours do; a few particles near the obstacles
        c.advance()
    # a fixed colour range: the automatic one moves a little at every draw, so two draws of
    # one state would not be the same picture
    c.display.auto_range = False
    c.display.value_range = (0.0, 1.0)
    cam = Camera2D(RECT[2], RECT[3])
    cam.fit(sim.geometry.lower, sim.geometry.upper)
    return c, cam


def _render(ctx, renderer, fbo, c, cam, clear=True, repaint=None) -> np.ndarray:
    renderer.render(c, cam, RECT, target=fbo, clear=clear, repaint=repaint)
    data = fbo.read(viewport=RECT, components=3, alignment=1)
    return np.frombuffer(data, np.uint8).reshape(RECT[3], RECT[2], 3).astype(int)


# something drawn over the view last frame (as ImGui's overlay is): a red box; x, y
# (bottom-left), w, h in the framebuffer
BOX = (RECT[0] + 40, RECT[1] + 200, 70, 30)


def _paint_box(ctx, fbo) -> None:
    fbo.use()
    ctx.clear(1.0, 0.0, 0.0, 1.0, viewport=BOX)
    ctx.scissor = None


def _box_tiles(grid) -> np.ndarray:
    """The mask of the 32-pixel tiles that BOX touches."""
    repaint = np.zeros(grid, np.uint8)
    tx0, ty0 = (BOX[0] - RECT[0]) // 32, (BOX[1] - RECT[1]) // 32
    tx1, ty1 = (BOX[0] + BOX[2] - 1 - RECT[0]) // 32, (BOX[1] + BOX[3] - 1 - RECT[1]) // 32
    repaint[ty0:ty1 + 1, tx0:tx1 + 1] = 1
    return repaint


def _gl_and_cpu(ctx, c, cam):
    """The same scene through the GL sprites and the CPU splat: both pictures, the pixels each
    drew (off the background), the coverage IoU and the colour differences where both drew."""
    from sphfluid.viewer.renderer import BACKGROUND, Renderer

    fbo = ctx.simple_framebuffer(FB)
    gl = _render(ctx, Renderer(ctx, "gl"), fbo, c, cam)
    cpu = _render(ctx, Renderer(ctx, "cpu"), fbo, c, cam)
    bg = np.round(np.array(BACKGROUND[:3]) * 255)
    drawn_gl, drawn_cpu = np.abs(gl - bg).sum(-1) > 6, np.abs(cpu - bg).sum(-1) > 6
    iou = (drawn_gl & drawn_cpu).sum() / (drawn_gl | drawn_cpu).sum()
    both = drawn_gl & drawn_cpu
    return gl, cpu, drawn_gl, drawn_cpu, iou, np.abs(gl[both] - cpu[both])


def test_cpu_splat_draws_the_picture_the_gl_sprites_draw(gl_context, obstacles):
    c, cam = obstacles
    _, _, _, _, iou, diff = _gl_and_cpu(gl_context, c, cam)
    # the same discs: only pixels whose centre lies on a disc's edge may go either way
    assert iou > 0.99, f"coverage IoU {iou:.3f}"
    # the same colour lookup and rim: GL rounds its float colours to 8 bits too, so most
    # pixels agree to the unit; where discs overlap the same particle wins in both
    assert np.median(diff) <= 1 and np.mean(diff.max(axis=1) <= 2) > 0.99, (np.median(diff), diff.max())


def test_partial_repaint_equals_a_full_redraw(gl_context, obstacles):
    from sphfluid.viewer.renderer import Renderer

    ctx = gl_context
    c, cam = obstacles
    fbo = ctx.simple_framebuffer(FB)
    r = Renderer(ctx, "cpu")
    _render(ctx, r, fbo, c, cam)                       # last frame's picture, in full
    grid = r.tile_grid(2, RECT)
    _paint_box(ctx, fbo)
    for _ in range(3):
        c.advance()                                    # the particles move
    partial = _render(ctx, r, fbo, c, cam, clear=False, repaint=_box_tiles(grid))
    full = _render(ctx, Renderer(ctx, "cpu"), fbo, c, cam)
    np.testing.assert_array_equal(partial, full)
    # and the test can fail: without the box's tiles the red stays
    _paint_box(ctx, fbo)
    c.advance()
    stale = _render(ctx, r, fbo, c, cam, clear=False, repaint=np.zeros(grid, np.uint8))
    assert (np.abs(stale - _render(ctx, Renderer(ctx, "cpu"), fbo, c, cam)).sum(-1) > 0).sum() > 1000


def test_an_unchanged_state_is_not_splatted_again(gl_context, obstacles):
    from sphfluid.viewer.renderer import Renderer

    ctx = gl_context
    c, cam = obstacles
    fbo = ctx.simple_framebuffer(FB)
    r = Renderer(ctx, "cpu")
    first = _render(ctx, r, fbo, c, cam)
    image = r._splat.image.copy()
    r._splat.image[:] = 0          # were it splatted again, this would not matter; reused, it must
    again = _render(ctx, r, fbo, c, cam)
    np.testing.assert_array_equal(again, first)        # the texture still holds the picture
    r._splat.image[:] = image
    c.advance()
    moved = _render(ctx, r, fbo, c, cam)
    assert (moved != first).any(), "a step draws anew"


def test_a_splat_prepared_on_the_helper_thread_is_used_or_redone(gl_context, obstacles):
    from sphfluid.viewer.renderer import Renderer

    ctx = gl_context
    c, cam = obstacles
    fbo = ctx.simple_framebuffer(FB)
    r = Renderer(ctx, "cpu")
    _render(ctx, r, fbo, c, cam)
    grid = r.tile_grid(2, RECT)
    c.advance()
    r.prepare(c, cam, RECT)                 # as the app does once the frame's steps are done
    assert r._prepared is not None and r._prepared.future is not None
    partial = _render(ctx, r, fbo, c, cam, clear=False, repaint=np.zeros(grid, np.uint8))
    np.testing.assert_array_equal(partial, _render(ctx, Renderer(ctx, "cpu"), fbo, c, cam))
    # the panel steps the simulation after the splat was started: it is done again
    c.advance()
    r.prepare(c, cam, RECT)
    c.step_once()
    partial = _render(ctx, r, fbo, c, cam, clear=False, repaint=np.zeros(grid, np.uint8))
    np.testing.assert_array_equal(partial, _render(ctx, Renderer(ctx, "cpu"), fbo, c, cam))


# --- 3D: spheres with a depth buffer ----------------------------------------------------
LUT = np.linspace(0.0, 1.0, 256 * 3, dtype=np.float32).reshape(256, 3)


def _decode(img: np.ndarray) -> np.ndarray:
    """(h, w) uint32 RGBA -> (h, w, 4) int."""
    return img.view(np.uint8).reshape(*img.shape, 4).astype(int)


def _spheres(x, values, w=160, h=120, diameter=0.1):
    cam = Camera3D(w, h)
    cam.fit([-1.0, -1.0, -1.0], [1.0, 1.0, 1.0])
    s = SphereSplatter(w, h)
    s.draw(np.asarray(x, float), np.asarray(values, np.float32), (0.0, 1.0), LUT, cam.matrix(),
           diameter * cam.sprite_scale(), 255.0)
    return s, cam


def test_sphere_splat_puts_shaded_discs_where_the_projection_says():
    pts = np.array([[0.0, 0.0, 0.0], [0.5, 0.3, -0.2], [-0.4, -0.5, 0.3]])
    s, cam = _spheres(pts, [0.2, 0.5, 0.9], diameter=0.4)
    img = _decode(s.image)
    screen = cam.world_to_screen(pts)              # pixels, y down from the top
    clip = np.column_stack([pts, np.ones(3)]) @ cam.matrix().T
    radii = []
    for (sx, sy), cw, v in zip(screen, clip[:, 3], [0.2, 0.5, 0.9]):
        r = 0.5 * 0.4 * cam.sprite_scale() / cw    # the GL path's point size over 2
        radii.append(r)
        ys, xs = np.mgrid[0:s.height, 0:s.width]
        # image row 0 is the bottom: the pixel centres within r of the projected centre
        near = (xs + 0.5 - sx) ** 2 + (ys + 0.5 - (s.height - sy)) ** 2 <= (r - 1.0) ** 2
        assert near.sum() > 10 and (img[near][:, 3] == 255).all(), "covered where projected"
        # the centre pixel: n = (0, 0, 1), so colour * (0.35 + 0.65 l.z) + 0.25 l.z^24
        cy, cx = int(s.height - sy), int(sx)
        expect = np.clip(np.interp(v * 256 - 0.5, np.arange(256), LUT[:, 0]) * (0.35 + 0.65 * LIGHT[2])
                         + 0.25 * LIGHT[2] ** 24, 0, 1) * 255
        assert abs(img[cy, cx, 0] - expect) < 12, (img[cy, cx], expect)  # the centre pixel is < 1/2 px off
    far = np.ones((s.height, s.width), bool)
    for (sx, sy), r in zip(screen, radii):
        ys, xs = np.mgrid[0:s.height, 0:s.width]
        far &= (xs + 0.5 - sx) ** 2 + (ys + 0.5 - (s.height - sy)) ** 2 > (r + 1.0) ** 2
    assert (s.image[far] == 0).all(), "nothing drawn away from the particles"
    assert s.tiles.sum() >= 1 and s.dirty.sum() == s.tiles.sum()


def test_a_nearer_sphere_covers_a_farther_one_whatever_the_order():
    cam = Camera3D(160, 120)
    cam.fit([-1.0, -1.0, -1.0], [1.0, 1.0, 1.0])
    f = cam.forward()
    near, far = cam.target - 0.5 * f, cam.target + 0.5 * f   # on one ray through the view's centre
    a, _ = _spheres([near, far], [0.0, 1.0])
    b, _ = _spheres([far, near], [1.0, 0.0])
    np.testing.assert_array_equal(a.image, b.image)
    only_near, _ = _spheres([near], [0.0])
    np.testing.assert_array_equal(a.image[only_near.image != 0], only_near.image[only_near.image != 0])
    assert (a.depth[only_near.image != 0] < 1.0).all()
    # the farther sphere is smaller (perspective) and behind: hidden whole, in either order
    only_far, _ = _spheres([far], [1.0])
    assert 0 < (only_far.image != 0).sum() < (only_near.image != 0).sum()
    assert ((a.image != 0) == (only_near.image != 0)).all()
    # drawn alone, the farther one has the other colour: the test can tell them apart
    assert (only_far.image[only_far.image != 0] != a.image[only_far.image != 0]).all()


@pytest.fixture
def dam_3d():
    sim = sphfluid.Simulation.from_scene("dam-break", dim=3, particle_spacing=0.03)
    c = ViewerController(sim, "dam-break", substeps=5)
    for _ in range(3):
        c.advance()
    c.display.auto_range = False
    c.display.value_range = (0.0, 1.0)
    cam = Camera3D(RECT[2], RECT[3])
    cam.fit(sim.geometry.lower, sim.geometry.upper)
    cam.yaw += 0.3             # the block seen at a slant: spheres overlap in depth
    return c, cam


def test_cpu_spheres_draw_the_picture_the_gl_sprites_draw(gl_context, dam_3d):
    c, cam = dam_3d
    gl, cpu, drawn_gl, drawn_cpu, iou, diff = _gl_and_cpu(gl_context, c, cam)
    assert drawn_gl.mean() > 0.03, "the block and the walls are in the picture"
    # the same sprites (size, centre) and walls: only pixels whose centre lies on a disc's
    # edge may go either way (the CPU projects in float64, GL in float32)
    assert iou > 0.99, f"coverage IoU {iou:.3f}"
    # the same shading, rounded to 8 bits by both; where two spheres meet at (nearly) one
    # depth, or a wall passes a sphere, the depth test may pick the other one: a few pixels
    assert np.median(diff) <= 1 and np.mean(diff.max(axis=1) <= 2) > 0.99, (np.median(diff), diff.max())
    assert np.abs(gl[drawn_gl].mean(0) - cpu[drawn_cpu].mean(0)).max() < 1.0


def test_a_3d_splat_prepared_on_the_helper_thread_is_the_same_picture(gl_context, dam_3d):
    from sphfluid.viewer.renderer import Renderer

    ctx = gl_context
    c, cam = dam_3d
    fbo = ctx.simple_framebuffer(FB)
    r = Renderer(ctx, "cpu")
    _render(ctx, r, fbo, c, cam)
    c.advance()
    r.prepare(c, cam, RECT)
    assert r._prepared is not None and r._prepared.future is not None
    prepared = _render(ctx, r, fbo, c, cam)
    np.testing.assert_array_equal(prepared, _render(ctx, Renderer(ctx, "cpu"), fbo, c, cam))
    cam.orbit(25.0, 10.0)          # the camera moves after the splat was started: done again, walls too
    c.advance()
    r.prepare(c, cam, RECT)
    cam.orbit(-40.0, 0.0)
    moved = _render(ctx, r, fbo, c, cam)
    np.testing.assert_array_equal(moved, _render(ctx, Renderer(ctx, "cpu"), fbo, c, cam))


def test_a_3d_partial_repaint_equals_a_full_redraw(gl_context, dam_3d):
    from sphfluid.viewer.renderer import Renderer

    ctx = gl_context
    c, cam = dam_3d
    fbo = ctx.simple_framebuffer(FB)
    r = Renderer(ctx, "cpu")
    _render(ctx, r, fbo, c, cam)                       # last frame's picture, in full
    grid = r.tile_grid(3, RECT)
    assert grid is not None, "3D CPU particles are drawn from tiles too"
    _paint_box(ctx, fbo)
    for _ in range(3):
        c.advance()                                    # the particles move (the walls stay)
    repaint = _box_tiles(grid)
    partial = _render(ctx, r, fbo, c, cam, clear=False, repaint=lambda moved: repaint)
    full = _render(ctx, Renderer(ctx, "cpu"), fbo, c, cam)
    np.testing.assert_array_equal(partial, full)


def test_the_two_threads_draw_the_picture_one_pass_draws():
    from sphfluid.viewer.splat import splat_spheres

    rng = np.random.default_rng(3)
    x = rng.uniform([-1.0, -1.0, -1.0], [1.0, 0.2, 1.0], (3000, 3))   # more in the lower rows
    v = rng.uniform(0.0, 1.0, 3000).astype(np.float32)
    cam = Camera3D(200, 150)
    cam.fit([-1.0, -1.0, -1.0], [1.0, 1.0, 1.0])
    one, two = SphereSplatter(200, 150, threads=1), SphereSplatter(200, 150, threads=2)
    walls = np.zeros((150, 200, 4), np.uint8)
    walls[70, :] = 200                              # a wall line across the split, as deep as the target
    walls[70, :, 3] = 255
    clip = cam.matrix() @ np.append(cam.target, 1.0)
    wall_depth = np.full((150, 200), 0.5 * clip[2] / clip[3] + 0.5, np.float32)
    for s in (one, two):
        s.set_static(walls, wall_depth)
        for _ in range(2):                          # the second time restores the tiles drawn the first
            s.splat(x, v, (0.0, 1.0), LUT, cam.matrix(), 0.08 * cam.sprite_scale(), 255.0)
    np.testing.assert_array_equal(one.image, two.image)
    np.testing.assert_array_equal(one.depth, two.depth)
    np.testing.assert_array_equal(one.tiles, two.tiles)
    ref = SphereSplatter(200, 150)
    ref.set_static(walls, wall_depth)
    splat_spheres(ref.image, ref.depth, ref.tiles, ref.static_image, ref.static_depth, ref.static_tiles, x, v,
                  0.0, 1.0, LUT, cam.matrix(), 0.08 * cam.sprite_scale(), 255.0)
    np.testing.assert_array_equal(ref.image, two.image)
    assert (two.image[70] == 0xFFC8C8C8).any() and (two.image[70] != 0xFFC8C8C8).any(), \
        "the wall hides and is hidden"
