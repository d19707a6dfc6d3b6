"""Drawing the fluid with moderngl: particles, walls and obstacles.

The particles are drawn straight into the window's default framebuffer, in the
rectangle of the fluid view, from hello_imgui's ``before_imgui_render`` callback
(app.py): before ImGui draws the panels and the overlay. (An offscreen texture shown
through ``imgui.image`` costs a blended full-view quad more per frame, which on Mesa's
software rasteriser was the largest single cost of a frame.) A screenshot or a video
frame is one ``read()`` of that rectangle right after drawing.

Two ways to draw the particles (``particle_renderer``):

* "gl" (on a GPU, or asked for): GL points from one interleaved float32 buffer (x, y,
  z, value); the vertex shader sizes each sprite from the particle spacing
  (orthographic in 2D, divided by clip w in 3D) and looks its colour up in a 256 x 1
  colour-map texture; the fragment shader cuts a disc out of it (flat with a soft rim
  in 2D, a lit sphere impostor in 3D, depth-tested).
* "cpu" (on software OpenGL): splat.py draws the same discs (2D), or the same lit
  spheres with a depth buffer of its own (3D), into an image on the CPU (on a helper
  thread, see :meth:`Renderer.prepare`), and its 32 x 32 tiles that hold something
  are uploaded and shown. In 2D the tiles are composited with a static layer of walls
  and obstacles (a texture). In 3D the walls' static layer (drawn with GL offscreen,
  colour and depth read back when the camera moves) is the image's starting point, so
  the splat's depth test hides walls behind particles and particles behind walls.
  A frame that keeps the last frame's pixels (compositor.py; in 3D only while the
  camera stands still) repaints only the tiles that changed.

GL state: the pass sets every flag it uses (``enable_only``), its own viewport and
scissor, and switches them off again afterwards; ImGui's OpenGL 3 back end sets up
the rest of its state itself.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import math
import time
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass

import moderngl
import numpy as np

from .. import colormaps
from .splat import DiscSplatter, SphereSplatter, tile_grid

BACKGROUND = (0.075, 0.085, 0.105, 1.0)
WALL_COLOR = (0.55, 0.60, 0.68, 1.0)
OBSTACLE_FILL = (0.33, 0.35, 0.40, 1.0)
OBSTACLE_EDGE = (0.70, 0.74, 0.80, 1.0)

# The colour-map lookup is per particle, in the vertex shader: on Mesa's llvmpipe a
# texture fetch per fragment made the particle pass about twice as slow.
PARTICLE_VS = """
#version 330
uniform mat4 u_mvp;
uniform float u_diameter;      // metres
uniform float u_sprite_scale;  // pixels per metre (at clip w = 1 when u_perspective)
uniform int u_perspective;
uniform vec2 u_range;
uniform float u_max_size;
uniform sampler2D u_colormap;
in vec4 in_particle;           // x, y, z, value
flat out vec3 v_color;
void main() {
    gl_Position = u_mvp * vec4(in_particle.xyz, 1.0);
    float size = u_diameter * u_sprite_scale;
    if (u_perspective == 1) size /= max(gl_Position.w, 1e-6);
    gl_PointSize = clamp(size, 1.0, u_max_size);
    float span = u_range.y - u_range.x;
    float t = clamp((in_particle.w - u_range.x) / (span != 0.0 ? span : 1.0), 0.0, 1.0);
    v_color = textureLod(u_colormap, vec2(t, 0.5), 0.0).rgb;
}
"""

PARTICLE_FS = """
#version 330
uniform int u_perspective;
flat in vec3 v_color;
out vec4 f_color;
void main() {
    vec2 d = gl_PointCoord * 2.0 - 1.0;
    float r2 = dot(d, d);
    if (r2 > 1.0) discard;
    vec3 c;
    if (u_perspective == 1) {  // a lit sphere impostor
        vec3 n = vec3(d.x, -d.y, sqrt(1.0 - r2));
        vec3 l = normalize(vec3(0.45, 0.75, 0.55));
        float diffuse = max(dot(n, l), 0.0);
        float s1 = max(dot(reflect(-l, n), vec3(0.0, 0.0, 1.0)), 0.0);
        float s4 = (s1 * s1) * (s1 * s1);
        float spec = s4 * s4 * s4 * s4 * s4 * s4;  // s1^24 without pow(), which is slow on llvmpipe
        c = v_color * (0.35 + 0.65 * diffuse) + 0.25 * spec;
    } else {                   // a flat disc with a soft rim
        c = v_color * (1.0 - 0.12 * r2);
    }
    f_color = vec4(c, 1.0);
}
"""

# The CPU-splatted 2D picture (splat.py) reaches the window through these: one triangle
# list over the tiles to draw, each fragment reading its own pixel of the particle
# image and of the static layer (walls and obstacles, drawn once per view into a
# texture), so that a tile is repainted whole, walls included, and nothing outside the
# tiles is touched (the overlay kept from the last frame may lie there, overlay.py).
# Layers: background < particles < obstacle fill < obstacle edges and walls, as the
# GL path draws them. texture() with nearest filtering at the pixel centre, not
# texelFetch(): llvmpipe's fast 8-bit path takes the former, about 35 % less time a
# pixel. Alphas are 0 or 1, so mix() picks a layer exactly.
SPLAT_VS = """
#version 330
uniform vec2 u_size;           // the view, pixels
in vec2 in_pixel;
out vec2 v_uv;
void main() {
    v_uv = in_pixel / u_size;
    gl_Position = vec4(v_uv * 2.0 - 1.0, 0.0, 1.0);
}
"""

# 3D: the walls are in the image already (splat.py), so no static layer is sampled
SPLAT3D_FS = """
#version 330
uniform sampler2D u_image;
uniform vec3 u_background;
in vec2 v_uv;
out vec4 f_color;
void main() {
    vec4 p = texture(u_image, v_uv);
    f_color = vec4(mix(u_background, p.rgb, p.a), 1.0);
}
"""

SPLAT_FS = """
#version 330
uniform sampler2D u_image;
uniform sampler2D u_static;
uniform vec3 u_background;
in vec2 v_uv;
out vec4 f_color;
void main() {
    vec4 p = texture(u_image, v_uv);
    vec4 s = texture(u_static, v_uv);
    f_color = vec4(mix(mix(u_background, p.rgb, p.a), s.rgb, s.a), 1.0);
}
"""

#: Renderer strings of Mesa's software rasterisers (ctx.info["GL_RENDERER"]).
SOFTWARE_RENDERERS = ("llvmpipe", "softpipe", "swrast", "software rasterizer")

FLAT_VS = """
#version 330
uniform mat4 u_mvp;
in vec3 in_pos;
void main() { gl_Position = u_mvp * vec4(in_pos, 1.0); }
"""

FLAT_FS = """
#version 330
uniform vec4 u_color;
out vec4 f_color;
void main() { f_color = u_color; }
"""


def _gl_matrix(m: np.ndarray) -> bytes:
    return np.ascontiguousarray(m.T, dtype="f4").tobytes()


class _SubImageUpload:
    """glTexSubImage2D of a sub-rectangle of a larger image, through GL_UNPACK_ROW_LENGTH (ctypes).

    moderngl's Texture.write takes a contiguous buffer only, so a run of tiles inside
    the particle image would need a copy first, or whole image rows: every frame all
    rows have a dirty tile somewhere (the title at the top, the colour bar at the
    bottom), which made the upload the whole 2.8 MB image. This uploads just the runs.
    ``available`` is False where libGL cannot be loaded; then whole rows are written.
    """

    GL_TEXTURE_2D, GL_RGBA, GL_UNSIGNED_BYTE, GL_UNPACK_ROW_LENGTH = 0x0DE1, 0x1908, 0x1401, 0x0CF2

    def __init__(self):
        self.available = False
        try:
            lib = ctypes.CDLL(ctypes.util.find_library("GL") or "libGL.so.1")
            self._sub = lib.glTexSubImage2D
            self._sub.argtypes = [ctypes.c_uint, ctypes.c_int, ctypes.c_int, ctypes.c_int, ctypes.c_int,
                                  ctypes.c_int, ctypes.c_uint, ctypes.c_uint, ctypes.c_void_p]
            self._sub.restype = None
            self._store = lib.glPixelStorei
            self._store.argtypes = [ctypes.c_uint, ctypes.c_int]
            self._store.restype = None
            self.available = True
        except (OSError, AttributeError):
            pass

    def __call__(self, texture: moderngl.Texture, image: np.ndarray, rects) -> None:
        """Upload ``rects`` (x, y, w, h) of the (h, w) uint32 ``image`` into the same place of ``texture``."""
        texture.use(0)  # binds it to GL_TEXTURE_2D on unit 0
        base, width = image.ctypes.data, image.shape[1]
        self._store(self.GL_UNPACK_ROW_LENGTH, width)
        try:
            for x, y, w, h in rects:
                self._sub(self.GL_TEXTURE_2D, 0, x, y, w, h, self.GL_RGBA, self.GL_UNSIGNED_BYTE,
                          base + 4 * (y * width + x))
        finally:
            self._store(self.GL_UNPACK_ROW_LENGTH, 0)


@dataclass
class _Prepared:
    """A splat started by Renderer.prepare: for which picture, with which colours."""

    key: tuple
    rng: tuple
    values: np.ndarray
    lut_name: str | None = None
    future: Future | None = None
    previous: np.ndarray | None = None   # the tiles occupied before it (its result)


def software_renderer(ctx: moderngl.Context) -> bool:
    """True when ``ctx`` is Mesa's software rasteriser (where GL points are costly)."""
    name = str(ctx.info.get("GL_RENDERER", "")).lower()
    return any(s in name for s in SOFTWARE_RENDERERS)


PARTICLE_RENDERERS = ("auto", "gl", "cpu")


class Renderer:
    """Owns the GL objects; ``render(controller, camera, rect)`` draws one picture.

    ``particle_renderer``: "gl" draws the particles as GL point sprites (depth-tested
    in 3D), "cpu" splats them on the CPU (splat.py: discs in 2D, depth-tested spheres
    in 3D) and shows the image; "auto" picks "cpu" on software OpenGL, "gl" otherwise.
    """

    def __init__(self, ctx: moderngl.Context | None = None, particle_renderer: str = "auto"):
        self.ctx = ctx or moderngl.create_context()
        if particle_renderer not in PARTICLE_RENDERERS:
            raise ValueError(f"particle_renderer must be one of {', '.join(PARTICLE_RENDERERS)}")
        if particle_renderer == "auto":
            particle_renderer = "cpu" if software_renderer(self.ctx) else "gl"
        self.particle_renderer = particle_renderer
        self.particles = self.ctx.program(vertex_shader=PARTICLE_VS, fragment_shader=PARTICLE_FS)
        self.flat = self.ctx.program(vertex_shader=FLAT_VS, fragment_shader=FLAT_FS)
        self.splat_program = self.ctx.program(vertex_shader=SPLAT_VS, fragment_shader=SPLAT_FS)
        self.splat3d_program = self.ctx.program(vertex_shader=SPLAT_VS, fragment_shader=SPLAT3D_FS)
        self._splat = None       # DiscSplatter (2D) or SphereSplatter (3D) of the current view size
        self._splat_key = None   # what its image shows (renderer.render's key)
        self._splat_previous = None  # tiles on screen, when a discarded prepared splat moved the marks
        self._prepared: _Prepared | None = None
        self._helper: ThreadPoolExecutor | None = None
        self._static_tex = None  # walls and obstacles of the view (the tiles' top layer)
        self._static_fbo = None
        self._static_key = None
        self._static3d_fbo = None  # 3D: the walls drawn with depth, read back into the SphereSplatter
        self._static3d_key = None
        self._repainted_in_part = False
        self._upload = _SubImageUpload()
        self._splat_tex = None
        self._splat_vbo = None
        self._splat_vao = None
        self._splat3d_vao = None
        self._splat_generation = 0
        self.max_point_size = float(self.ctx.info.get("GL_POINT_SIZE_RANGE", (1.0, 64.0))[1])
        self._capacity = 0
        self._vbo = None
        self._vao = None
        self._host = np.zeros((0, 4), dtype="f4")
        self._values = np.zeros(0, dtype="f4")
        self._lut_name = None
        self._lut = self.ctx.texture((colormaps.LUT_SIZE, 1), 3, dtype="f1")
        self._lut.filter = (moderngl.LINEAR, moderngl.LINEAR)
        self._lut.repeat_x = self._lut.repeat_y = False
        self.pixel_scale = 1.0  # framebuffer pixels per ImGui pixel (HiDPI)
        self.rect = (0, 0, 16, 16)  # x, y (bottom-left, framebuffer pixels), width, height
        self._walls = None       # (vao lines, vao obstacle fill, vao obstacle edges)
        self._walls_key = None

    # --- one picture ----------------------------------------------------------------
    def clear_window(self, color=BACKGROUND) -> None:
        """Clear the whole window (colour and depth) at the start of a frame.

        One clear of the whole framebuffer: llvmpipe (Mesa's software rasteriser) does
        that as a per-tile fill, while a clear of part of it (scissored, or with a
        viewport) is drawn as a quad, pixel by pixel (docs/developer/performance.md).
        So the panels and the fluid view share one
        background colour (ImGui's window backgrounds are transparent, see app.py) and
        :meth:`render` is told not to clear again (``clear=False``).
        """
        ctx = self.ctx
        ctx.screen.use()
        ctx.scissor = None
        ctx.clear(*color, depth=1.0)

    def clear_area(self, rect, color=BACKGROUND) -> None:
        """Clear a rectangle (x, y from the bottom-left, w, h; framebuffer pixels) of the window:
        a panel drawn again alone (compositor.py). A quad on llvmpipe, ~2 ns a pixel."""
        ctx = self.ctx
        ctx.screen.use()
        ctx.clear(*color, viewport=tuple(int(v) for v in rect))
        ctx.scissor = None

    def tile_grid(self, dim: int, rect) -> tuple[int, int] | None:
        """The particle image's (rows, columns) of tiles for a view ``rect``, or None where the
        view is not drawn from tiles (GL points): then it cannot be repainted in part."""
        if self.particle_renderer != "cpu":
            return None
        return tile_grid(int(rect[2]), int(rect[3]))

    def render(self, controller, camera, rect: tuple[int, int, int, int], target=None, clear: bool = True,
               repaint=None) -> float:
        """Draw the current state into ``rect`` (x, y from the bottom-left, w, h; framebuffer pixels)
        of ``target`` (default: the window's framebuffer); returns the CPU seconds it took.

        ``clear=False``: the rectangle already holds the background (and depth 1), as
        after :meth:`clear_window`. ``repaint`` (CPU particles only, with
        ``clear=False``): the rectangle still holds the last frame's picture; the tiles
        whose particles changed are repainted, and the tiles set in ``repaint``: a
        :meth:`tile_grid` mask (where something else was drawn over the view), or a
        function that gets the particles' repainted tiles and returns that mask (the
        overlay's choice depends on them, overlay.py)."""
        t0 = time.perf_counter()
        sim = controller.sim
        state = sim.state
        disp = controller.display
        n, dim = state.n, state.dim
        self._ensure_capacity(n)
        splat = self.particle_renderer == "cpu"
        job = self._take_prepared(controller, camera, rect) if splat else None
        if job is not None:
            values, rng = job.values, job.rng
        else:
            values, rng = controller.color_values(self._values[:n])
        if not splat:
            host = self._host[:n]
            host[:, :dim] = state.x
            if dim == 2:
                host[:, 2] = 0.0
            host[:, 3] = values
            self._vbo.write(host)
        if self._lut_name != disp.colormap:
            self._lut_u8 = np.ascontiguousarray(colormaps.lut(disp.colormap) * 255).astype("u1")
            self._lut.write(self._lut_u8.tobytes())
            self._lut_float = self._lut_u8.astype(np.float32) / 255.0  # what the shader's texture holds
            self._lut_name = disp.colormap

        ctx = self.ctx
        self.rect = tuple(int(v) for v in rect)
        (target or ctx.screen).use()
        # the CPU picture is one textured pass: no depth test (3D has its own depth buffer)
        ctx.enable_only(moderngl.NOTHING if splat else
                        moderngl.PROGRAM_POINT_SIZE | (moderngl.DEPTH_TEST if dim == 3 else moderngl.NOTHING))
        if clear and dim == 3 and not splat:
            ctx.clear(*BACKGROUND, depth=1.0, viewport=self.rect)
        elif clear:  # no GL depth test in 2D or on the CPU path, so no depth to clear
            ctx.clear(*BACKGROUND, viewport=self.rect)
        ctx.viewport = self.rect
        ctx.scissor = self.rect
        mvp = _gl_matrix(camera.matrix())
        perspective = 1 if dim == 3 else 0

        self._ensure_walls(sim.geometry, dim)
        diameter = float(disp.particle_scale * sim.params.particle_spacing)
        self._repainted_in_part = False
        if splat and dim == 3:
            if self._ensure_splatter(dim):
                job = None
            self._ensure_static_layer_3d(mvp, disp.show_obstacles, target)
            key = self._picture_key(controller, camera, self.rect) + (rng,)
            self._repainted_in_part = not clear and repaint is not None
            self._draw_splat(state.x, values, rng, camera, diameter, None if clear else repaint, key, job)
        elif splat:
            self._ensure_static_layer(mvp, disp.show_obstacles, target)
            key = self._picture_key(controller, camera, self.rect) + (rng,)
            self._repainted_in_part = not clear and repaint is not None
            self._draw_splat(state.x, values, rng, camera, diameter, None if clear else repaint, key, job)
        else:
            p = self.particles
            p["u_mvp"].write(mvp)
            p["u_diameter"].value = diameter
            p["u_sprite_scale"].value = float(camera.sprite_scale()) * self.pixel_scale
            p["u_perspective"].value = perspective
            p["u_range"].value = (float(rng[0]), float(rng[1]))
            p["u_max_size"].value = self.max_point_size
            p["u_colormap"].value = 0
            self._lut.use(0)
            self._vao.render(moderngl.POINTS, vertices=n)
        # the obstacles over the particles' edges (the sprites reach half a disc into them);
        # a partial repaint (CPU particles) draws them in its tiles from the static layer,
        # and the 3D CPU picture holds them already (depth-tested against the particles)
        if not (splat and (self._repainted_in_part or dim == 3)):
            self.flat["u_mvp"].write(mvp)
            self._draw_static(disp.show_obstacles)

        ctx.scissor = None
        ctx.enable_only(moderngl.NOTHING)
        return time.perf_counter() - t0

    def _draw_static(self, show_obstacles: bool) -> None:
        """Obstacle fill, obstacle edges and walls with the flat program (its u_mvp set)."""
        lines, fill, edges = self._walls
        if show_obstacles and fill is not None:
            self.flat["u_color"].value = OBSTACLE_FILL
            fill.render(moderngl.TRIANGLES)
        if show_obstacles and edges is not None:
            self.flat["u_color"].value = OBSTACLE_EDGE
            edges.render(moderngl.LINES)
        self.flat["u_color"].value = WALL_COLOR
        lines.render(moderngl.LINES)

    def _ensure_static_layer(self, mvp: bytes, show_obstacles: bool, target) -> None:
        """The walls and obstacles of this view as a texture (alpha 1 where drawn), made on a change."""
        w, h = self.rect[2], self.rect[3]
        key = (w, h, mvp, show_obstacles, self._walls_key)
        if key == self._static_key:
            return
        ctx = self.ctx
        if self._static_tex is None or self._static_tex.size != (w, h):
            if self._static_tex is not None:
                self._static_fbo.release()
                self._static_tex.release()
            self._static_tex = ctx.texture((w, h), 4, dtype="f1")
            self._static_tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
            self._static_fbo = ctx.framebuffer([self._static_tex])
        self._static_fbo.use()
        ctx.viewport = (0, 0, w, h)
        ctx.scissor = None
        ctx.clear(0.0, 0.0, 0.0, 0.0)
        self.flat["u_mvp"].write(mvp)
        self._draw_static(show_obstacles)
        (target or ctx.screen).use()
        ctx.viewport = self.rect
        ctx.scissor = self.rect
        self._static_key = key

    def _ensure_static_layer_3d(self, mvp: bytes, show_obstacles: bool, target) -> None:
        """3D CPU particles: the walls and obstacle edges drawn with GL (depth-tested) offscreen,
        their colour and window depth read back into the SphereSplatter, on a change."""
        w, h = self.rect[2], self.rect[3]
        key = (w, h, mvp, show_obstacles, self._walls_key, self._splat_generation)
        if key == self._static3d_key:
            return
        ctx = self.ctx
        fbo = self._static3d_fbo
        if fbo is None or fbo.size != (w, h):
            if fbo is not None:
                for a in (*fbo.color_attachments, fbo.depth_attachment):
                    a.release()
                fbo.release()
            fbo = self._static3d_fbo = ctx.framebuffer([ctx.renderbuffer((w, h), 4)], ctx.depth_renderbuffer((w, h)))
        fbo.use()
        ctx.viewport = (0, 0, w, h)
        ctx.scissor = None
        ctx.enable_only(moderngl.DEPTH_TEST)
        ctx.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
        self.flat["u_mvp"].write(mvp)
        self._draw_static(show_obstacles)
        rgba = np.frombuffer(fbo.read(components=4, alignment=1), np.uint8).reshape(h, w, 4)
        depth = np.frombuffer(fbo.read(components=1, attachment=-1, alignment=1, dtype="f4"), np.float32)
        self._splat.set_static(rgba, depth.reshape(h, w))
        ctx.enable_only(moderngl.NOTHING)
        (target or ctx.screen).use()
        ctx.viewport = self.rect
        ctx.scissor = self.rect
        self._static3d_key = key

    # --- the particles splatted on the CPU -------------------------------------------------
    def _picture_key(self, controller, camera, rect) -> tuple:
        """What the particle image depends on, but its colour range (the caller adds it)."""
        sim, disp = controller.sim, controller.display
        return (sim.step_count, controller.build_generation, id(sim.state.x), sim.state.n, disp.quantity,
                disp.colormap, float(disp.particle_scale * sim.params.particle_spacing),
                camera.matrix().tobytes(), tuple(int(v) for v in rect), self.pixel_scale,
                sim.state.dim, id(sim.geometry), disp.show_obstacles)  # the last three: 3D's walls

    def prepare(self, controller, camera, rect) -> None:
        """Start splatting this frame's particles on a helper thread (CPU particles only).

        Called once the frame's simulation is done, with the last frame's view
        rectangle; the image is then made while ImGui builds the panels (Numba's splat
        holds no GIL), and :meth:`render` picks it up if nothing it depends on changed
        in between (a Step or Reset from the panel, a camera move, a resize), or else
        splats again itself. The positions are copied first: the panel may step the
        simulation meanwhile.
        """
        if self.particle_renderer != "cpu" or self._prepared is not None:
            return
        w, h = int(rect[2]), int(rect[3])
        if (self._splat is None or (self._splat.width, self._splat.height) != (w, h) or self._lut_name is None
                or self._splat_dim() != controller.dim):
            return  # the first frame at a size (or dimension) is splatted in render()
        sim, disp = controller.sim, controller.display
        n = sim.state.n
        self._ensure_capacity(n)
        values, rng = controller.color_values(np.empty(n, dtype=np.float32))
        key = self._picture_key(controller, camera, rect)
        job = _Prepared(key=key, rng=rng, values=values)
        if key + (rng,) != self._splat_key:  # else the image is this picture already
            x = np.array(sim.state.x, copy=True)
            diameter = float(disp.particle_scale * sim.params.particle_spacing)
            lut = self._lut_float if self._lut_name == disp.colormap else (
                np.ascontiguousarray(colormaps.lut(disp.colormap) * 255).astype("u1").astype(np.float32) / 255.0)
            job.lut_name = disp.colormap
            if self._helper is None:
                self._helper = ThreadPoolExecutor(max_workers=1, thread_name_prefix="viewer-splat")
            job.future = self._helper.submit(self._splat.splat, x, values, rng, lut,
                                             *self._view_args(camera, diameter, controller.dim))
        self._prepared = job

    def _take_prepared(self, controller, camera, rect):
        """The prepared job if it is this frame's picture, else None (its thread is waited for either way)."""
        job, self._prepared = self._prepared, None
        if job is None:
            return None
        if job.future is not None:
            job.previous = job.future.result()
        if job.key != self._picture_key(controller, camera, rect):
            if job.previous is not None:
                self._splat_previous = job.previous  # the tiles on screen are still the last frame's
            return None
        return job

    def _splat_dim(self) -> int:
        return 3 if isinstance(self._splat, SphereSplatter) else 2

    def _view_args(self, camera, diameter: float, dim: int) -> tuple:
        """The splatter's camera arguments: 2D (centre, pixels per metre, disc radius in pixels),
        3D (MVP, sprite diameter in pixels at clip w = 1, GL's largest point size), as the
        GL path's uniforms."""
        if dim == 3:
            return camera.matrix(), diameter * float(camera.sprite_scale()) * self.pixel_scale, self.max_point_size
        ppm = float(camera.sprite_scale()) * self.pixel_scale
        return camera.center, ppm, 0.5 * diameter * ppm

    def _ensure_splatter(self, dim: int) -> bool:
        """The splatter and its texture for the view size and dimension; True when made anew."""
        ctx = self.ctx
        _, _, w, h = self.rect
        if self._splat is not None and (self._splat.width, self._splat.height) == (w, h) and self._splat_dim() == dim:
            return False
        self._splat = (SphereSplatter if dim == 3 else DiscSplatter)(w, h)
        self._splat_generation += 1
        self._splat_key = None
        self._splat_previous = None
        if self._splat_tex is not None:
            self._splat_tex.release()
            self._splat_vao.release()
            self._splat3d_vao.release()
            self._splat_vbo.release()
        self._splat_tex = ctx.texture((w, h), 4, dtype="f1")
        self._splat_tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
        self._splat_vbo = ctx.buffer(reserve=self._splat.quads.nbytes, dynamic=True)
        self._splat_vao = ctx.vertex_array(self.splat_program, [(self._splat_vbo, "2f", "in_pixel")])
        self._splat3d_vao = ctx.vertex_array(self.splat3d_program, [(self._splat_vbo, "2f", "in_pixel")])
        return True

    def _draw_splat(self, x: np.ndarray, values: np.ndarray, rng, camera, diameter: float, repaint, key,
                    job=None) -> None:
        """The particles through splat.py: the image on the CPU, shown over the tiles to draw."""
        _, _, w, h = self.rect
        dim = 3 if x.shape[1] == 3 else 2
        if self._ensure_splatter(dim):
            job = None
        if job is not None and job.future is not None and job.lut_name != self._lut_name:
            job = None  # the colour map changed under it (a rare race with the panel)
        if key == self._splat_key:
            previous = None                          # the texture holds this picture already
        elif job is not None and job.previous is not None:
            previous = job.previous                  # splatted on the helper thread
        else:
            previous = self._splat.splat(x, values, rng, self._lut_float, *self._view_args(camera, diameter, dim))
            if self._splat_previous is not None:   # a discarded prepared splat came in between
                previous = self._splat_previous
        if callable(repaint):
            moved = (previous | self._splat.tiles) if previous is not None else np.zeros_like(self._splat.tiles)
            repaint = repaint(moved)
        if previous is None:
            k = self._splat.redraw(repaint)
            upload = False
        else:
            k = self._splat.finish(previous, repaint)
            upload = True
        self._splat_previous = None
        self._splat_key = key
        if k == 0:
            return
        if upload and self._upload.available:
            self._upload(self._splat_tex, self._splat.image, self._splat.runs())
        elif upload:
            for row0, row1 in self._splat.bands():
                self._splat_tex.write(self._splat.image[row0:row1], viewport=(0, row0, w, row1 - row0))
        self._splat_vbo.write(self._splat.quads[:k])
        sp = self.splat3d_program if dim == 3 else self.splat_program
        sp["u_size"].value = (float(w), float(h))
        sp["u_background"].value = tuple(float(c) for c in BACKGROUND[:3])
        sp["u_image"].value = 0
        if dim == 2:
            sp["u_static"].value = 1
            self._static_tex.use(1)
        self._splat_tex.use(0)
        (self._splat3d_vao if dim == 3 else self._splat_vao).render(moderngl.TRIANGLES, vertices=k)

    def read(self) -> np.ndarray:
        """The picture just drawn, as (height, width, 3) uint8, top row first.

        Call it right after :meth:`render`, before ImGui draws over the window.
        """
        x, y, w, h = self.rect
        data = self.ctx.screen.read(viewport=(x, y, w, h), components=3, alignment=1)
        img = np.frombuffer(data, dtype=np.uint8).reshape(h, w, 3)
        return np.ascontiguousarray(img[::-1])

    # --- buffers --------------------------------------------------------------------
    def _ensure_capacity(self, n: int) -> None:
        if n <= self._capacity and self._vao is not None:
            return
        cap = max(1024, int(n * 1.25))
        if self._vao is not None:
            self._vao.release()
            self._vbo.release()
        self._vbo = self.ctx.buffer(reserve=cap * 16, dynamic=True)
        self._vao = self.ctx.vertex_array(self.particles, [(self._vbo, "4f", "in_particle")])
        self._host = np.zeros((cap, 4), dtype="f4")
        self._values = np.zeros(cap, dtype="f4")
        self._capacity = cap

    def _ensure_walls(self, geometry, dim: int) -> None:
        key = (id(geometry), dim)
        if key == self._walls_key:
            return
        if self._walls is not None:
            for vao in self._walls:
                if vao is not None:
                    vao.release()
        lines, tris, edges = wall_geometry(geometry)
        self._walls = (self._flat_vao(lines), self._flat_vao(tris), self._flat_vao(edges))
        self._walls_key = key

    def _flat_vao(self, verts: np.ndarray):
        if verts.size == 0:
            return None
        buf = self.ctx.buffer(np.ascontiguousarray(verts, dtype="f4").tobytes())
        return self.ctx.vertex_array(self.flat, [(buf, "3f", "in_pos")])


# --- geometry as line and triangle lists (pure NumPy) ---------------------------------
def _pad3(p: np.ndarray) -> np.ndarray:
    p = np.atleast_2d(np.asarray(p, float))
    return np.column_stack([p, np.zeros((len(p), 3 - p.shape[1]))]) if p.shape[1] < 3 else p


def _box_edges(lower, upper) -> np.ndarray:
    lo, hi = _pad3(lower)[0], _pad3(upper)[0]
    if len(np.asarray(lower)) == 2:
        c = np.array([[lo[0], lo[1], 0], [hi[0], lo[1], 0], [hi[0], hi[1], 0], [lo[0], hi[1], 0]])
        return c[[0, 1, 1, 2, 2, 3, 3, 0]]
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    pairs = [(a, b) for a in range(8) for b in range(a + 1, 8) if bin(a ^ b).count("1") == 1]
    return corners[np.array(pairs).ravel()]


def _clip_polygon(poly: np.ndarray, normal: np.ndarray, offset: float) -> np.ndarray:
    """Sutherland-Hodgman: the part of convex polygon ``poly`` with normal . x <= offset."""
    if len(poly) == 0:
        return poly
    out = []
    for i in range(len(poly)):
        a, b = poly[i], poly[(i + 1) % len(poly)]
        da, db = normal @ a - offset, normal @ b - offset
        if da <= 0:
            out.append(a)
        if (da < 0 < db) or (db < 0 < da):
            out.append(a + (b - a) * (da / (da - db)))
    return np.array(out)


def _polytope_2d(rows: np.ndarray, lower, upper) -> np.ndarray:
    lo, hi = np.asarray(lower, float), np.asarray(upper, float)
    poly = np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]])
    for r in rows:
        poly = _clip_polygon(poly, r[:2], r[2])
    return poly


def _polytope_3d_edges(rows: np.ndarray, lower, upper) -> np.ndarray:
    """Edges of {x : n.x <= d for all rows} within the domain box, as a line list."""
    lo, hi = np.asarray(lower, float), np.asarray(upper, float)
    eye = np.eye(3)
    box = np.column_stack([np.vstack([eye, -eye]), np.concatenate([hi, -lo])])
    planes = np.vstack([rows, box])
    m = len(planes)
    verts, active = [], []
    for i in range(m):
        for j in range(i + 1, m):
            for k in range(j + 1, m):
                a = planes[[i, j, k], :3]
                if abs(np.linalg.det(a)) < 1e-12:
                    continue
                x = np.linalg.solve(a, planes[[i, j, k], 3])
                if np.all(planes[:, :3] @ x - planes[:, 3] <= 1e-9):
                    verts.append(x)
                    active.append({q for q in range(m) if abs(planes[q, :3] @ x - planes[q, 3]) <= 1e-9})
    out = []
    for a in range(len(verts)):
        for b in range(a + 1, len(verts)):
            if len(active[a] & active[b]) >= 2 and np.linalg.norm(verts[a] - verts[b]) > 1e-9:
                out += [verts[a], verts[b]]
    return np.array(out).reshape(-1, 3)


def _circle(center, radius, segments: int = 48, axes=(0, 1)) -> np.ndarray:
    t = np.linspace(0.0, 2.0 * math.pi, segments, endpoint=False)
    pts = np.zeros((segments, 3))
    c = _pad3(center)[0]
    pts[:] = c
    pts[:, axes[0]] += radius * np.cos(t)
    pts[:, axes[1]] += radius * np.sin(t)
    return pts


def wall_geometry(geometry) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(domain line list, obstacle triangle list, obstacle edge line list), all (k, 3)."""
    dim = geometry.dim
    lines = _box_edges(geometry.lower, geometry.upper)
    tris, edges = [], []
    for q in range(geometry.n_polytopes):
        rows = geometry.planes[geometry.poly_start[q]: geometry.poly_start[q + 1]]
        if dim == 2:
            poly = _polytope_2d(rows, geometry.lower, geometry.upper)
            if len(poly) < 3:
                continue
            p3 = _pad3(poly)
            tris += [v for i in range(1, len(p3) - 1) for v in (p3[0], p3[i], p3[i + 1])]
            edges += [v for i in range(len(p3)) for v in (p3[i], p3[(i + 1) % len(p3)])]
        else:
            edges += list(_polytope_3d_edges(rows, geometry.lower, geometry.upper))
    for s in geometry.spheres:
        c, r = s[:-1], s[-1]
        rings = [(0, 1)] if dim == 2 else [(0, 1), (1, 2), (0, 2)]
        for axes in rings:
            ring = _circle(c, r, axes=axes)
            edges += [v for i in range(len(ring)) for v in (ring[i], ring[(i + 1) % len(ring)])]
            if dim == 2:
                cc = _pad3(c)[0]
                tris += [v for i in range(len(ring)) for v in (cc, ring[i], ring[(i + 1) % len(ring)])]
    as3 = lambda v: np.array(v, dtype=float).reshape(-1, 3)  # noqa: E731
    return as3(lines), as3(tris), as3(edges)
