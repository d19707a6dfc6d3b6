"""Headless pictures of the particles, coloured by speed: the frames of the mp4/gif outputs.

No display is needed. Two back ends draw the same picture:

* ``gl``: moderngl with a standalone EGL context (``create_standalone_context(backend="egl")``).
  On a machine without a GPU, Mesa's llvmpipe software rasteriser serves EGL (Debian
  packages libegl1, libegl-mesa0, libgl1-mesa-dri), so this is also the software path.
  Particles are point sprites: round, with a depth test and sphere shading in 3D.
* ``numpy``: pure NumPy splatting, used when no GL context can be made (or asked for
  with ``backend="numpy"``): discs drawn far to near (painter's order), so the nearest
  particle wins each pixel, like the depth test.

View: 2D is an orthographic picture of the whole domain (y up), with the domain
interior and the obstacles drawn. 3D is a perspective view from the front, a little
above and to the right, with the domain box's edges drawn. The colour is
``|v| / speed_scale`` through the viewer's "water" map on a dark background.
"""

from __future__ import annotations

import math
import os

import numpy as np

from ..colormaps import lut
from .formats import frame_fields, speed

BACKGROUND = np.array([0.07, 0.075, 0.09])  # outside the domain / 3D backdrop
DOMAIN_FILL = np.array([0.11, 0.12, 0.145])  # the 2D tank's interior
OBSTACLE = np.array([0.42, 0.43, 0.46])
EDGE = np.array([0.35, 0.37, 0.42])

# the viewer's default map for speed ("water": deep blue -> cyan -> foam white), from the
# shared tables, so a video is coloured as the viewer colours
COLORMAP = lut("water").astype(np.float64)

BACKENDS = ("auto", "gl", "numpy")


def colormap(values: np.ndarray) -> np.ndarray:
    """(n,) values in [0, 1] (clipped) -> (n, 3) RGB floats."""
    idx = np.clip(np.nan_to_num(values) * 255.0, 0, 255).astype(np.int64)
    return COLORMAP[idx]


def speed_scale(sim) -> float:
    """Speed that maps to the top of the colour map: the free-fall speed over the domain height.

    Fixed for the whole run (a per-frame maximum would make the colours flicker);
    with no gravity, 1.5 x the fastest initial speed, at least 0.1 m/s. A run sets
    ``sim.video_speed_scale`` to the scale of its start and carries it in its checkpoint
    (io/run.py), so a resumed run colours as the uninterrupted one.
    """
    fixed = getattr(sim, "video_speed_scale", None)
    if fixed:
        return float(fixed)
    return speed_scale_for(sim.params.gravity, sim.scene.domain_lower, sim.scene.domain_upper, sim.state.v)


def speed_scale_for(gravity, lower, upper, v: np.ndarray) -> float:
    """:func:`speed_scale` from its ingredients: gravity, the domain, the velocities at the start."""
    g = float(np.linalg.norm(np.asarray(gravity, dtype=float)))
    height = float(np.asarray(upper)[1] - np.asarray(lower)[1])
    v = np.asarray(v, dtype=float)
    v0 = float(np.sqrt(np.einsum("ij,ij->i", v, v)).max()) if v.size else 0.0
    return max(math.sqrt(2.0 * g * height), 1.5 * v0, 0.1)


def image_size(dim: int, lower, upper, width: int, block: int = 16) -> tuple[int, int]:
    """(width, height) in pixels, both multiples of ``block`` (H.264 needs even sizes)."""
    width = max(block, int(round(width / block)) * block)
    if dim == 2:
        ext = np.asarray(upper, float) - np.asarray(lower, float)
        aspect = (ext[1] + 0.08 * ext.max()) / (ext[0] + 0.08 * ext.max())
        height = int(round(width * min(max(aspect, 0.25), 2.0) / block)) * block
    else:
        height = int(round(width * 0.75 / block)) * block
    return width, max(block, height)


# --- views: world -> pixel ---------------------------------------------------------------

class OrthoView:
    """2D: the domain, with a margin, fitted into the picture; y up."""

    perspective = False

    def __init__(self, lower, upper, size):
        self.size = size
        lower, upper = np.asarray(lower, float), np.asarray(upper, float)
        w, h = size
        margin = 0.04 * (upper - lower).max()
        lo, hi = lower - margin, upper + margin
        self.scale = min(w / (hi[0] - lo[0]), h / (hi[1] - lo[1]))  # pixels per metre
        center = 0.5 * (lo + hi)
        self.offset = np.array([w / 2.0, h / 2.0]) - self.scale * center

    def project(self, x):
        """(n, 2) world -> (n, 2) pixel coordinates (column, row from the top), depth 0."""
        px = self.scale * x[:, :2] + self.offset
        return np.column_stack([px[:, 0], self.size[1] - px[:, 1]]), np.zeros(x.shape[0])

    def radius_px(self, radius, depth):
        return np.full(np.shape(depth), radius * self.scale)

    def gl_matrix(self) -> np.ndarray:
        # world -> clip: x_ndc = 2 px / w - 1 (y up in GL, as in the world)
        w, h = self.size
        m = np.eye(4)
        m[0, 0] = 2 * self.scale / w
        m[0, 3] = 2 * self.offset[0] / w - 1
        m[1, 1] = 2 * self.scale / h
        m[1, 3] = 2 * self.offset[1] / h - 1
        m[2, 2] = 0.0
        return m


class PerspectiveView:
    """3D: a camera in front of the domain (+z side), raised and turned a little, looking at its centre."""

    perspective = True

    def __init__(self, lower, upper, size, azimuth=28.0, elevation=22.0, fov=40.0):
        self.size = size
        lower, upper = np.asarray(lower, float), np.asarray(upper, float)
        center = 0.5 * (lower + upper)
        radius = 0.5 * np.linalg.norm(upper - lower)
        self.fov = math.radians(fov)
        distance = radius / math.sin(0.5 * self.fov) * 1.02
        az, el = math.radians(azimuth), math.radians(elevation)
        eye = center + distance * np.array([math.sin(az) * math.cos(el), math.sin(el), math.cos(az) * math.cos(el)])
        f = center - eye
        f /= np.linalg.norm(f)
        r = np.cross(f, [0.0, 1.0, 0.0])
        r /= np.linalg.norm(r)
        u = np.cross(r, f)
        self.eye, self.right, self.up, self.forward = eye, r, u, f
        self.near, self.far = max(distance - 2 * radius, 1e-3 * distance), distance + 2 * radius
        w, h = size
        self.focal = 0.5 * h / math.tan(0.5 * self.fov)  # pixels

    def camera(self, x):
        d = x - self.eye
        return d @ self.right, d @ self.up, d @ self.forward  # depth > 0 in front

    def project(self, x):
        cx, cy, depth = self.camera(x)
        z = np.maximum(depth, 1e-9)
        w, h = self.size
        col = w / 2.0 + self.focal * cx / z
        row = h / 2.0 - self.focal * cy / z
        return np.column_stack([col, row]), depth

    def radius_px(self, radius, depth):
        return radius * self.focal / np.maximum(depth, 1e-9)

    def gl_matrix(self) -> np.ndarray:
        w, h = self.size
        view = np.eye(4)
        view[0, :3], view[1, :3], view[2, :3] = self.right, self.up, -self.forward
        view[:3, 3] = -view[:3, :3] @ self.eye
        f = 1.0 / math.tan(0.5 * self.fov)
        n, fa = self.near, self.far
        proj = np.zeros((4, 4))
        proj[0, 0] = f * h / w
        proj[1, 1] = f
        proj[2, 2] = (fa + n) / (n - fa)
        proj[2, 3] = 2 * fa * n / (n - fa)
        proj[3, 2] = -1.0
        return proj @ view


# --- static background (NumPy, once per renderer) ---------------------------------------

def _background(dim, view, geometry, size) -> np.ndarray:
    w, h = size
    img = np.empty((h, w, 3))
    img[:] = BACKGROUND
    if geometry is None:
        return img
    if dim == 2:
        cols, rows = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
        wx = (cols - view.offset[0]) / view.scale
        wy = ((h - rows) - view.offset[1]) / view.scale
        pts = np.column_stack([wx.ravel(), wy.ravel()])
        inside = ~geometry.outside_domain(pts)
        img.reshape(-1, 3)[inside] = DOMAIN_FILL
        solid = geometry.inside_obstacle(pts) & inside
        img.reshape(-1, 3)[solid] = OBSTACLE
        return img
    lo, hi = geometry.lower, geometry.upper
    corners = np.array([[hi[i] if (k >> i) & 1 else lo[i] for i in range(3)] for k in range(8)])
    for a in range(8):
        for b in range(a + 1, 8):
            if bin(a ^ b).count("1") != 1:
                continue
            t = np.linspace(0.0, 1.0, 4 * max(w, h))[:, None]
            px, depth = view.project(corners[a] + t * (corners[b] - corners[a]))
            ok = depth > 0
            c = px[ok, 0].astype(np.int64)
            r = px[ok, 1].astype(np.int64)
            keep = (c >= 0) & (c < w) & (r >= 0) & (r < h)
            img[r[keep], c[keep]] = EDGE
    return img


# --- GL context (one per process; EGL needs no display) --------------------------------

_GL = {"ctx": None, "error": None}


def gl_context():
    """The process' standalone moderngl context, or None (the reason is in gl_error())."""
    if _GL["ctx"] is not None or _GL["error"] is not None:
        return _GL["ctx"]
    if os.environ.get("SPHFLUID_RENDER") == "numpy":
        _GL["error"] = "SPHFLUID_RENDER=numpy"
        return None
    try:
        import moderngl  # noqa: PLC0415 - optional, heavy
    except ImportError as exc:
        _GL["error"] = f"moderngl is not installed ({exc})"
        return None
    errors = []
    attempts = [{"backend": "egl"}]
    if os.environ.get("DISPLAY"):
        attempts.append({})  # GLX on a real or virtual (Xvfb) display
    for kwargs in attempts:
        try:
            ctx = moderngl.create_standalone_context(require=330, **kwargs)
            _GL["ctx"] = ctx
            return ctx
        except Exception as exc:  # noqa: BLE001 - any failure means "no GL here"
            errors.append(f"{kwargs.get('backend', 'glx')}: {exc}")
    _GL["error"] = "; ".join(errors)
    return None


def gl_error() -> str | None:
    return _GL["error"]


_VERTEX = """
#version 330
in vec3 in_pos;
in float in_value;
uniform mat4 mvp;
uniform float radius_px;   // 2D: the point radius in pixels; 3D: radius in world units x focal length
uniform bool perspective;
out float v_value;
void main() {
    vec4 p = mvp * vec4(in_pos, 1.0);
    gl_Position = p;
    gl_PointSize = max(2.0, 2.0 * (perspective ? radius_px / p.w : radius_px));
    v_value = in_value;
}
"""

_FRAGMENT = """
#version 330
uniform sampler2D cmap;
uniform bool shaded;
in float v_value;
out vec4 color;
void main() {
    vec2 c = gl_PointCoord * 2.0 - 1.0;
    float r2 = dot(c, c);
    if (r2 > 1.0) discard;
    vec3 rgb = texture(cmap, vec2(clamp(v_value, 0.0, 1.0) * (255.0 / 256.0) + 0.5 / 256.0, 0.5)).rgb;
    if (shaded) {
        vec3 n = vec3(c.x, -c.y, sqrt(1.0 - r2));
        rgb *= 0.35 + 0.65 * max(dot(n, normalize(vec3(-0.4, 0.6, 0.7))), 0.0);
        // the sprite is a sphere: push the depth of its rim back, so crossings look right
        gl_FragDepth = gl_FragCoord.z + (1.0 - n.z) * 0.0005;
    } else {
        gl_FragDepth = gl_FragCoord.z;
    }
    color = vec4(rgb, 1.0);
}
"""


class Renderer:
    """Pictures of one scene's particles: ``render(x, value) -> (h, w, 3) uint8``.

    ``value`` is the colour in [0, 1] (speed / speed_scale). ``radius`` is the world
    radius of a particle (half the spacing). ``backend``: auto (GL, else NumPy), gl or numpy.
    """

    def __init__(self, dim: int, lower, upper, size: tuple[int, int], radius: float, geometry=None,
                 backend: str = "auto"):
        if backend not in BACKENDS:
            raise ValueError(f"backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
        self.dim = dim
        self.size = (int(size[0]), int(size[1]))
        self.radius = float(radius)
        self.view = OrthoView(lower, upper, self.size) if dim == 2 else PerspectiveView(lower, upper, self.size)
        self.background = _background(dim, self.view, geometry, self.size)
        self._gl = None
        self.backend = "numpy"
        if backend in ("auto", "gl"):
            ctx = gl_context()
            if ctx is None and backend == "gl":
                raise RuntimeError(f"no OpenGL context could be made: {gl_error()}")
            if ctx is not None:
                self._setup_gl(ctx)
                self.backend = "gl"

    # --- GL ---------------------------------------------------------------------------
    def _setup_gl(self, ctx) -> None:
        import moderngl  # noqa: PLC0415 - moderngl: the render extra

        prog = ctx.program(vertex_shader=_VERTEX, fragment_shader=_FRAGMENT)
        cmap = ctx.texture((256, 1), 3, (COLORMAP * 255).astype("u1").tobytes())
        cmap.filter = (moderngl.LINEAR, moderngl.LINEAR)
        cmap.repeat_x = False
        fbo = ctx.framebuffer(color_attachments=[ctx.renderbuffer(self.size, components=4)],
                              depth_attachment=ctx.depth_renderbuffer(self.size))
        self._gl = {"ctx": ctx, "prog": prog, "cmap": cmap, "fbo": fbo, "n": -1, "vbo": None, "vao": None}
        prog["mvp"].write(self.view.gl_matrix().T.astype("f4").tobytes())
        prog["perspective"].value = bool(self.view.perspective)
        prog["shaded"].value = self.dim == 3
        prog["radius_px"].value = float(self.radius * (self.view.focal if self.dim == 3 else self.view.scale))

    def _render_gl(self, x: np.ndarray, value: np.ndarray) -> np.ndarray:
        import moderngl  # noqa: PLC0415 - moderngl: the render extra

        g = self._gl
        ctx = g["ctx"]
        n = x.shape[0]
        data = np.zeros((n, 4), dtype="f4")
        data[:, : x.shape[1]] = x
        data[:, 3] = value
        if g["n"] != n:
            for key in ("vao", "vbo"):
                if g[key] is not None:
                    g[key].release()
            g["vbo"] = ctx.buffer(reserve=max(16, data.nbytes))
            g["vao"] = ctx.vertex_array(g["prog"], [(g["vbo"], "3f 1f", "in_pos", "in_value")])
            g["n"] = n
        g["vbo"].write(data.tobytes())
        g["fbo"].use()
        ctx.viewport = (0, 0, *self.size)
        ctx.enable(moderngl.PROGRAM_POINT_SIZE | moderngl.DEPTH_TEST)
        ctx.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
        g["cmap"].use(0)
        g["prog"]["cmap"].value = 0
        g["vao"].render(moderngl.POINTS, vertices=n)
        raw = g["fbo"].read(components=4, dtype="f1")
        rgba = np.frombuffer(raw, dtype=np.uint8).reshape(self.size[1], self.size[0], 4)[::-1]
        alpha = (rgba[..., 3:4] > 0).astype(np.float64)
        return self.background * (1.0 - alpha) + rgba[..., :3] / 255.0 * alpha

    # --- NumPy --------------------------------------------------------------------------
    def _render_numpy(self, x: np.ndarray, value: np.ndarray) -> np.ndarray:
        w, h = self.size
        img = self.background.copy()
        pix, depth = self.view.project(x)
        rad = self.view.radius_px(self.radius, depth)
        front = depth > 0 if self.view.perspective else np.ones(x.shape[0], bool)
        order = np.argsort(-depth[front], kind="stable")  # far first: the nearest is written last
        pix, rad, val = pix[front][order], rad[front][order], value[front][order]
        rgb = colormap(val)
        # group particles by their pixel radius so each group uses one disc stencil
        rint = np.maximum(1, np.ceil(rad)).astype(np.int64)
        all_idx, all_col, all_rank = [], [], []
        for r in np.unique(rint):
            sel = np.nonzero(rint == r)[0]
            oy, ox = np.mgrid[-r:r + 1, -r:r + 1]
            d2 = (ox * ox + oy * oy) / max(r * r, 1)
            disc = d2 <= 1.0
            ox, oy, d2 = ox[disc], oy[disc], d2[disc]
            if self.dim == 3:  # sphere normal (x right, y up, z to the camera), the GL path's light
                nz = np.sqrt(np.clip(1.0 - d2, 0.0, 1.0))
                lit = (-0.4 * ox / r - 0.6 * oy / r + 0.7 * nz) / math.sqrt(0.4**2 + 0.6**2 + 0.7**2)
                shade = 0.35 + 0.65 * np.maximum(lit, 0.0)
            else:
                shade = np.ones_like(d2)
            c = np.floor(pix[sel, 0])[:, None].astype(np.int64) + ox[None, :]
            rr = np.floor(pix[sel, 1])[:, None].astype(np.int64) + oy[None, :]
            ok = (c >= 0) & (c < w) & (rr >= 0) & (rr < h)
            all_idx.append((rr * w + c)[ok])
            all_col.append((rgb[sel][:, None, :] * shade[None, :, None]).reshape(-1, 3)[ok.ravel()])
            all_rank.append(np.broadcast_to(sel[:, None], ok.shape)[ok])
        if not all_idx:
            return img
        idx = np.concatenate(all_idx)
        col = np.concatenate(all_col)
        rank = np.concatenate(all_rank)
        # the last-drawn (highest rank = nearest) particle wins each pixel
        srt = np.lexsort((rank, idx))
        idx, col = idx[srt], col[srt]
        last = np.ones(idx.shape[0], bool)
        last[:-1] = idx[1:] != idx[:-1]
        img.reshape(-1, 3)[idx[last]] = col[last]
        return img

    def render(self, x: np.ndarray, value: np.ndarray) -> np.ndarray:
        """(h, w, 3) uint8 picture of particles at x (n, dim) coloured by value (n,) in [0, 1]."""
        x = np.asarray(x, dtype=np.float64)
        value = np.asarray(value, dtype=np.float64)
        img = self._render_gl(x, value) if self.backend == "gl" else self._render_numpy(x, value)
        return (np.clip(img, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)


def render_sim(sim, width: int = 960, backend: str = "auto") -> np.ndarray:
    """One picture of the simulation's current state (a convenience for scripts and tests)."""
    size = image_size(sim.dim, sim.scene.domain_lower, sim.scene.domain_upper, width)
    r = Renderer(sim.dim, sim.scene.domain_lower, sim.scene.domain_upper, size, 0.5 * sim.params.particle_spacing,
                 geometry=sim.geometry, backend=backend)
    f = frame_fields(sim)
    return r.render(f["x"], speed(f) / speed_scale(sim))
