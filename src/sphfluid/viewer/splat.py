"""Particles drawn on the CPU: discs (2D) or shaded spheres (3D) splatted into an image
that one GL pass shows.

Why: on Mesa's software rasteriser (llvmpipe) a GL point costs about half a
microsecond of set-up and rasterisation whatever its size, and writing the same discs
into an RGBA image in Numba costs a fifth of that (docs/developer/performance.md); the
picture then reaches the window as a texture drawn over the screen tiles that hold
particles (only the occupied 32 x 32 tiles are drawn, not the whole view). On a GPU the GL points are faster, so the renderer uses this path only on
software OpenGL (renderer.py decides).

2D (:func:`splat_discs`, :class:`DiscSplatter`): the picture is the one the
point-sprite shader draws (renderer.PARTICLE_FS, 2D): each particle is a disc of the
sprite's diameter covering the pixels whose centres lie inside it, coloured from the
colour map with the same linear lookup as the shader's 256 x 1 texture, darkened by
12 % towards its rim; later particles cover earlier ones, as GL points drawn in order
do.

3D (:func:`project_spheres` and :func:`draw_spheres`, or both in one call
:func:`splat_spheres`; :class:`SphereSplatter`): each particle is projected with
the camera's MVP matrix as the vertex shader does (clipped where its centre is outside
the clip volume), sized as the shader sizes a perspective sprite (diameter x pixels
per metre / clip w, clamped to [1, the GL maximum]) and shaded as PARTICLE_FS's lit
sphere impostor (normal from the disc offset, diffuse 0.35 + 0.65 n.l, specular 0.25
(r.z)^24). A depth buffer holds each pixel's window depth (the sprite centre's, as GL
points have one depth): a pixel is written only where the particle is nearer (GL's
LESS test), so nearer particles cover farther ones whatever the order. The walls and
obstacle edges (a static layer the renderer draws with GL and reads back, colour and
depth, when the camera moves) are copied in first, so they hide and are hidden as in
the GL path. The particles are projected once, then drawn in two parts of the image
rows on two threads (each part's own pixels and tiles), in an order that keeps a band
of rows in the cache and draws roughly front to back (:func:`project_spheres`).

Image layout: (height, width) uint32, one pixel R | G << 8 | B << 16 | A << 24 (the
bytes R, G, B, A of GL's RGBA8), row 0 at the bottom (GL's order), 0 where empty.
Depth (3D): (height, width) float32 window depth in [0, 1], 1 where empty.
"""

from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor

import numba as nb
import numpy as np

TILE = 32           # pixels per side of the tiles that are cleared, uploaded and drawn
RIM_DARKENING = 0.12  # as PARTICLE_FS: colour * (1 - 0.12 r^2), r the distance from the centre / radius
MAX_RADIUS = 64.0   # pixels; GL clamps point sizes too (GL_POINT_SIZE_RANGE)
BAND = 16           # 3D: image rows per band of the drawing order (splat_spheres)
DEPTH_BUCKETS = 64  # 3D: depth slabs of the front-to-back order within a band


@nb.njit(inline="always", cache=True, fastmath=True, error_model="numpy")
def lookup(lut, v, lo, inv_span):  # pragma: no cover - compiled
    """The shader's colour: the 256-texel row ``lut`` linearly filtered at t = (v - lo) / span in [0, 1]
    (non-finite values at 0); returns (r, g, b) in [0, 1]."""
    last = lut.shape[0] - 1
    t = (v - lo) * inv_span if math.isfinite(v) else 0.0
    t = min(max(t, 0.0), 1.0)
    u = min(max(t * (last + 1) - 0.5, 0.0), float(last))
    k0 = int(u)
    k1 = min(k0 + 1, last)
    f = u - k0
    return (lut[k0, 0] * (1.0 - f) + lut[k1, 0] * f, lut[k0, 1] * (1.0 - f) + lut[k1, 1] * f,
            lut[k0, 2] * (1.0 - f) + lut[k1, 2] * f)


@nb.njit(nogil=True, cache=True, fastmath=True, error_model="numpy")
def splat_discs(img, tiles, x, values, lo, hi, lut, cx, cy, ppm, radius):  # pragma: no cover - compiled
    """Clear the tiles drawn last time, then draw every particle's disc; returns the occupied tile count.

    img: (h, w) uint32 picture (layout in the module docstring); tiles: (ceil(h/TILE),
    ceil(w/TILE)) uint8, 1 for a tile drawn last time, and on return for one drawn now;
    x: (n, >=2) positions (m); values: (n,) colour values mapped from [lo, hi] onto the
    (256, 3) float table ``lut`` (0..1); cx, cy: the world point at the image centre (m);
    ppm: image pixels per metre; radius: disc radius in pixels.
    """
    h, w = img.shape
    th, tw = tiles.shape
    for ty in range(th):
        for tx in range(tw):
            if tiles[ty, tx]:
                for yy in range(ty * TILE, min((ty + 1) * TILE, h)):
                    for xx in range(tx * TILE, min((tx + 1) * TILE, w)):
                        img[yy, xx] = 0
                tiles[ty, tx] = 0
    r = min(max(radius, 0.5), MAX_RADIUS)  # GL: point size >= 1 pixel
    r2 = r * r
    inv_r2 = 1.0 / r2
    span = hi - lo
    inv_span = 1.0 / span if span != 0.0 else 1.0
    count = 0
    for i in range(x.shape[0]):
        px = (x[i, 0] - cx) * ppm + 0.5 * w
        py = (x[i, 1] - cy) * ppm + 0.5 * h
        if not (math.isfinite(px) and math.isfinite(py)):
            continue
        # pixels whose centre (xx + 0.5, yy + 0.5) is within r of (px, py)
        x0 = max(math.ceil(px - r - 0.5), 0)
        x1 = min(math.floor(px + r - 0.5) + 1, w)
        y0 = max(math.ceil(py - r - 0.5), 0)
        y1 = min(math.floor(py + r - 0.5) + 1, h)
        if x0 >= x1 or y0 >= y1:
            continue
        cr, cg, cb = lookup(lut, values[i], lo, inv_span)
        for yy in range(y0, y1):
            dy = yy + 0.5 - py
            for xx in range(x0, x1):
                dx = xx + 0.5 - px
                d2 = dx * dx + dy * dy
                if d2 <= r2:
                    s = (1.0 - RIM_DARKENING * d2 * inv_r2) * 255.0
                    img[yy, xx] = (np.uint32(int(cr * s + 0.5)) | (np.uint32(int(cg * s + 0.5)) << 8)
                                   | (np.uint32(int(cb * s + 0.5)) << 16) | np.uint32(0xFF000000))
        for ty in range(y0 // TILE, (y1 - 1) // TILE + 1):
            for tx in range(x0 // TILE, (x1 - 1) // TILE + 1):
                if not tiles[ty, tx]:
                    tiles[ty, tx] = 1
                    count += 1
    return count


# PARTICLE_FS's light (normalize(vec3(0.45, 0.75, 0.55))) and its shading constants
_L = (0.45, 0.75, 0.55)
_LN = math.sqrt(_L[0] ** 2 + _L[1] ** 2 + _L[2] ** 2)
LIGHT = (_L[0] / _LN, _L[1] / _LN, _L[2] / _LN)
AMBIENT, DIFFUSE, SPECULAR = 0.35, 0.65, 0.25  # c = colour * (0.35 + 0.65 n.l) + 0.25 (r.z)^24


@nb.njit(nogil=True, cache=True, fastmath=True, error_model="numpy")
def project_spheres(x, mvp, w, h, size_scale, max_size, sx, sy, sz, sr, order, band_start):  # pragma: no cover
    """Project the particles as PARTICLE_VS does and order them for :func:`draw_spheres`;
    returns (particles drawn, largest radius).

    x: (n, 3) positions (m); mvp: (4, 4) row-major clip = mvp @ [x, 1]; w, h: the image;
    size_scale: sprite diameter in pixels at clip w = 1 (diameter x pixels per metre);
    max_size: the largest sprite diameter (pixels). Out: sx, sy (pixel centre, row 0 at
    the bottom), sz (window depth), sr (radius, pixels): (n,) float32; order: (n,) int64,
    the particles to draw first, band by band (BAND image rows, by the centre), within a
    band roughly front to back (DEPTH_BUCKETS slabs of clip w, particle order kept within
    one); band_start: (bands + 1,) int64, where each band starts in ``order``.

    Why that order: a band's pixels and depths stay in the cache while its particles are
    drawn, and the depth test rejects most hidden pixels before they are shaded. It only
    saves work: the depth test makes the picture whatever the order.
    """
    m00, m01, m02, m03 = mvp[0, 0], mvp[0, 1], mvp[0, 2], mvp[0, 3]
    m10, m11, m12, m13 = mvp[1, 0], mvp[1, 1], mvp[1, 2], mvp[1, 3]
    m20, m21, m22, m23 = mvp[2, 0], mvp[2, 1], mvp[2, 2], mvp[2, 3]
    m30, m31, m32, m33 = mvp[3, 0], mvp[3, 1], mvp[3, 2], mvp[3, 3]
    n = x.shape[0]
    sw = np.empty(n, np.float32)
    wmin, wmax, rmax = np.inf, -np.inf, 0.0
    for i in range(n):
        X, Y, Z = x[i, 0], x[i, 1], x[i, 2]
        cw = m30 * X + m31 * Y + m32 * Z + m33
        sw[i] = -1.0
        if not cw > 0.0:          # behind the eye (or not finite): clipped
            continue
        cx = m00 * X + m01 * Y + m02 * Z + m03
        cy = m10 * X + m11 * Y + m12 * Z + m13
        cz = m20 * X + m21 * Y + m22 * Z + m23
        # GL clips a point by its vertex: outside the clip volume it is not drawn at all
        if not (abs(cx) <= cw and abs(cy) <= cw and abs(cz) <= cw):
            continue
        inv_w = 1.0 / cw
        sx[i] = (cx * inv_w + 1.0) * 0.5 * w
        sy[i] = (cy * inv_w + 1.0) * 0.5 * h
        sz[i] = 0.5 * cz * inv_w + 0.5
        r = 0.5 * min(max(size_scale / max(cw, 1e-6), 1.0), max_size)
        sr[i] = r
        sw[i] = cw
        wmin = min(wmin, cw)
        wmax = max(wmax, cw)
        rmax = max(rmax, r)
    nd = DEPTH_BUCKETS
    bands = (h + BAND - 1) // BAND
    keys = bands * nd                          # and key ``keys``: the clipped ones, last
    counts = np.zeros(keys + 1, np.int64)
    bucket = np.empty(n, np.int32)
    scale = (nd - 1) / (wmax - wmin) if wmax > wmin else 0.0
    for i in range(n):
        if sw[i] > 0.0:
            band = min(max(int(sy[i]), 0), h - 1) // BAND
            b = band * nd + min(int((sw[i] - wmin) * scale), nd - 1)
        else:
            b = keys
        bucket[i] = b
        counts[b] += 1
    start = 0
    for b in range(keys + 1):
        c = counts[b]
        counts[b] = start
        if b % nd == 0:
            band_start[b // nd] = start
        start += c
    drawn = counts[keys]
    for i in range(n):
        b = bucket[i]
        order[counts[b]] = i
        counts[b] += 1
    return drawn, rmax


@nb.njit(nogil=True, cache=True, fastmath=True, error_model="numpy")
def draw_spheres(img, depth, tiles, static_img, static_depth, static_tiles, tile_row0, tile_row1, values, lo, hi,
                 lut, sx, sy, sz, sr, order, band_start, rmax):  # pragma: no cover - compiled
    """The image rows of tile rows [tile_row0, tile_row1): restore the static layer over
    their tiles drawn last time, then draw the projected particles' (project_spheres)
    shaded spheres there, depth-tested; returns the occupied tile count of those rows.

    Two calls on disjoint tile rows touch disjoint pixels and tiles (they may run at once).
    img, depth, tiles: the picture (module docstring), its depth and tile marks;
    static_*: the same for the walls alone (the picture's starting point); values, lo,
    hi, lut: as :func:`splat_discs`'s; the rest: :func:`project_spheres`'s output.
    """
    h, w = img.shape
    tw = tiles.shape[1]
    row0, row1 = tile_row0 * TILE, min(tile_row1 * TILE, h)
    count = 0
    for ty in range(tile_row0, tile_row1):
        for tx in range(tw):
            if tiles[ty, tx] or static_tiles[ty, tx]:
                for yy in range(ty * TILE, min((ty + 1) * TILE, h)):
                    for xx in range(tx * TILE, min((tx + 1) * TILE, w)):
                        img[yy, xx] = static_img[yy, xx]
                        depth[yy, xx] = static_depth[yy, xx]
            tiles[ty, tx] = static_tiles[ty, tx]
            if tiles[ty, tx]:
                count += 1
    span = hi - lo
    inv_span = 1.0 / span if span != 0.0 else 1.0
    lx, ly, lz = LIGHT
    bands = band_start.shape[0] - 1
    # the bands whose particles may reach these rows
    b0 = max(int((row0 - rmax - 1.0) // BAND), 0)
    b1 = min(int((row1 + rmax + 1.0) // BAND) + 1, bands)
    for j in range(band_start[b0], band_start[b1]):
        i = order[j]
        px, py, zw, r = sx[i], sy[i], sz[i], np.float64(sr[i])
        r2 = r * r
        inv_r = 1.0 / r
        inv_r2 = inv_r * inv_r
        y0 = max(math.ceil(py - r - 0.5), row0)
        y1 = min(math.floor(py + r - 0.5) + 1, row1)
        if y0 >= y1:
            continue
        cr, cg, cb = lookup(lut, values[i], lo, inv_span)
        cr *= 255.0
        cg *= 255.0
        cb *= 255.0
        drawn = False
        dx0 = 0.5 - px
        for yy in range(y0, y1):
            dy = yy + 0.5 - py
            # the pixels of this row whose centres are within r of the centre
            half = r2 - dy * dy
            if half < 0.0:
                continue
            half = math.sqrt(half)
            x0 = max(math.ceil(px - half - 0.5), 0)
            x1 = min(math.floor(px + half - 0.5) + 1, w)
            drow = depth[yy]
            irow = img[yy]
            for xx in range(x0, x1):
                if zw < drow[xx]:
                    dx = xx + dx0
                    d2 = dx * dx + dy * dy
                    if d2 > r2:
                        continue
                    # PARTICLE_FS: n = (d.x, -d.y, sqrt(1 - r2)) with gl_PointCoord's y down,
                    # i.e. the window offset over the radius, y up
                    nx = dx * inv_r
                    ny = dy * inv_r
                    nz = math.sqrt(max(1.0 - d2 * inv_r2, 0.0))
                    ndl = nx * lx + ny * ly + nz * lz
                    diffuse = max(ndl, 0.0)
                    s1 = max(2.0 * ndl * nz - lz, 0.0)   # reflect(-l, n).z
                    s2 = s1 * s1
                    s4 = s2 * s2
                    s8 = s4 * s4
                    spec = s8 * s8 * s8 * SPECULAR * 255.0
                    a = AMBIENT + DIFFUSE * diffuse
                    red = min(cr * a + spec, 255.0)
                    green = min(cg * a + spec, 255.0)
                    blue = min(cb * a + spec, 255.0)
                    irow[xx] = (np.uint32(int(red + 0.5)) | (np.uint32(int(green + 0.5)) << 8)
                                | (np.uint32(int(blue + 0.5)) << 16) | np.uint32(0xFF000000))
                    drow[xx] = zw
                    drawn = True
        if drawn:
            xa = max(math.ceil(px - r - 0.5), 0)
            xb = min(math.floor(px + r - 0.5) + 1, w)
            for ty in range(y0 // TILE, (y1 - 1) // TILE + 1):
                for tx in range(xa // TILE, (xb - 1) // TILE + 1):
                    if not tiles[ty, tx]:
                        tiles[ty, tx] = 1
                        count += 1
    return count


@nb.njit(nogil=True, cache=True)
def splat_spheres(img, depth, tiles, static_img, static_depth, static_tiles, x, values, lo, hi, lut, mvp,
                  size_scale, max_size):  # pragma: no cover - compiled
    """:func:`project_spheres` then :func:`draw_spheres` over the whole image, in one call;
    returns the occupied tile count."""
    h, w = img.shape
    n = x.shape[0]
    sx = np.empty(n, np.float32)
    sy = np.empty(n, np.float32)
    sz = np.empty(n, np.float32)
    sr = np.empty(n, np.float32)
    order = np.empty(n, np.int64)
    band_start = np.empty((h + BAND - 1) // BAND + 1, np.int64)
    _, rmax = project_spheres(x, mvp, w, h, size_scale, max_size, sx, sy, sz, sr, order, band_start)
    return draw_spheres(img, depth, tiles, static_img, static_depth, static_tiles, 0, tiles.shape[0], values,
                        lo, hi, lut, sx, sy, sz, sr, order, band_start, rmax)

@nb.njit(nogil=True, cache=True)
def tile_quads(tiles, w, h, out):  # pragma: no cover - compiled
    """Triangles (pixel coordinates of the image) over the occupied tiles, runs of a row merged.

    out: (>= 6 * tiles.size, 2) float32; returns (vertex count, first row, end row) of
    the image rows the triangles cover (the rows to upload).
    """
    th, tw = tiles.shape
    k = 0
    row0, row1 = h, 0
    for ty in range(th):
        tx = 0
        while tx < tw:
            if not tiles[ty, tx]:
                tx += 1
                continue
            start = tx
            while tx < tw and tiles[ty, tx]:
                tx += 1
            x0, x1 = float(start * TILE), float(min(tx * TILE, w))
            y0, y1 = float(ty * TILE), float(min((ty + 1) * TILE, h))
            for vx, vy in ((x0, y0), (x1, y0), (x1, y1), (x0, y0), (x1, y1), (x0, y1)):
                out[k, 0] = vx
                out[k, 1] = vy
                k += 1
            row0 = min(row0, ty * TILE)
            row1 = max(row1, min((ty + 1) * TILE, h))
    return k, row0, row1


class DiscSplatter:
    """The CPU picture of one view size: the image, its tile marks and the triangles that show it."""

    def __init__(self, width: int, height: int):
        self.width, self.height = int(width), int(height)
        self.image = np.zeros((self.height, self.width), dtype=np.uint32)
        self.tiles = np.zeros(tile_grid(self.width, self.height), dtype=np.uint8)  # occupied now
        self.dirty = np.zeros_like(self.tiles)                                       # to draw now
        self.quads = np.zeros((6 * self.tiles.size, 2), dtype=np.float32)

    def draw(self, x: np.ndarray, values: np.ndarray, value_range, lut: np.ndarray, *view,
             repaint: np.ndarray | None = None) -> int:
        """Splat the particles; returns the vertex count of the triangles (``quads``) to draw.

        ``view``: :meth:`splat`'s camera arguments (2D: centre, pixels per metre, disc
        radius in pixels; 3D, :class:`SphereSplatter`: MVP matrix, size scale, maximum size).

        ``repaint`` None: the view was just cleared, so only the occupied tiles are
        drawn. Otherwise the view still holds the last picture: the tiles occupied last
        time or now are drawn, and those set in ``repaint`` (where something else was
        drawn over the view last frame), each pixel either a disc or the background.
        """
        previous = self.splat(x, values, value_range, lut, *view)
        return self.finish(previous, repaint)

    def splat(self, x: np.ndarray, values: np.ndarray, value_range, lut: np.ndarray, center,
              pixels_per_metre: float, radius_px: float) -> np.ndarray:
        """The image part of :meth:`draw` (no GIL held: it may run on another thread); returns
        the tiles occupied before, for :meth:`finish`."""
        previous = self.tiles.copy()
        splat_discs(self.image, self.tiles, x, values, float(value_range[0]), float(value_range[1]),
                    lut, float(center[0]), float(center[1]), float(pixels_per_metre), float(radius_px))
        return previous

    def finish(self, previous: np.ndarray, repaint: np.ndarray | None) -> int:
        """The tiles to draw after :meth:`splat` (see :meth:`draw`); returns the vertex count."""
        np.copyto(self.dirty, self.tiles)
        if repaint is not None:
            self.dirty |= previous
            self.dirty |= repaint.astype(np.uint8, copy=False)
        k, _, _ = tile_quads(self.dirty, self.width, self.height, self.quads)
        return int(k)

    def redraw(self, repaint: np.ndarray | None = None) -> int:
        """The same picture again (nothing moved): the tiles to draw, without splatting.

        ``repaint`` None: the view was cleared, so the occupied tiles are drawn again;
        otherwise the view still holds this picture and only the ``repaint`` tiles are
        drawn. The image (and the texture holding it) is unchanged.
        """
        if repaint is None:
            np.copyto(self.dirty, self.tiles)
        else:
            np.copyto(self.dirty, repaint.astype(np.uint8, copy=False))
        k, _, _ = tile_quads(self.dirty, self.width, self.height, self.quads)
        return int(k)

    def runs(self) -> list[tuple[int, int, int, int]]:
        """Rectangles (x, y, width, height; image pixels) of the runs of tiles to draw, row by row."""
        # tile_quads's triangles are these runs, row by row, two triangles (six vertices) each:
        # the first vertex is a run's (x0, y0), the third its (x1, y1)
        k, _, _ = tile_quads(self.dirty, self.width, self.height, self.quads)
        q = self.quads[:k].astype(np.int64)
        lo, hi = q[0::6], q[2::6]
        return list(zip(lo[:, 0].tolist(), lo[:, 1].tolist(), (hi[:, 0] - lo[:, 0]).tolist(),
                        (hi[:, 1] - lo[:, 1]).tolist()))

    def bands(self) -> list[tuple[int, int]]:
        """Row ranges [start, end) of the image covering the tiles to draw (the rows to upload)."""
        rows = np.flatnonzero(self.dirty.any(axis=1))
        out: list[tuple[int, int]] = []
        for r in rows:
            start, end = int(r) * TILE, min((int(r) + 1) * TILE, self.height)
            if out and out[-1][1] == start:
                out[-1] = (out[-1][0], end)
            else:
                out.append((start, end))
        return out


class SphereSplatter(DiscSplatter):
    """The 3D CPU picture of one view size: :class:`DiscSplatter`'s image, tiles and triangles,
    a depth buffer, and the static layer (walls) each picture starts from."""

    def __init__(self, width: int, height: int, threads: int = 2):
        super().__init__(width, height)
        self.depth = np.ones((self.height, self.width), dtype=np.float32)
        self.static_image = np.zeros_like(self.image)
        self.static_depth = np.ones_like(self.depth)
        self.static_tiles = np.zeros_like(self.tiles)
        self.threads = threads
        self._pool: ThreadPoolExecutor | None = None
        self._projected = None     # project_spheres's arrays (sx, sy, sz, sr, order), grown as needed
        self._band_start = np.empty((self.height + BAND - 1) // BAND + 1, np.int64)

    def set_static(self, rgba: np.ndarray | None = None, depth: np.ndarray | None = None) -> None:
        """The walls' picture: (h, w, 4) uint8 RGBA and (h, w) window depth, bottom row first
        (as GL reads them); alpha 0 (or None) where empty. The next splat starts from it."""
        if rgba is None:
            self.static_image[:] = 0
            self.static_depth[:] = 1.0
        else:
            self.static_image[:] = np.ascontiguousarray(rgba, dtype=np.uint8).view(np.uint32).reshape(
                self.height, self.width)
            empty = (self.static_image >> 24) == 0
            self.static_image[empty] = 0
            self.static_depth[:] = np.where(empty, np.float32(1.0), depth)
        th, tw = self.tiles.shape
        occupied = np.zeros((th * TILE, tw * TILE), dtype=bool)
        occupied[:self.height, :self.width] = self.static_image != 0
        self.static_tiles[:] = occupied.reshape(th, TILE, tw, TILE).any(axis=(1, 3))

    def splat(self, x: np.ndarray, values: np.ndarray, value_range, lut: np.ndarray, mvp,
              size_scale: float, max_size: float) -> np.ndarray:
        """The particles as depth-tested spheres over the static layer (no GIL held); returns the
        tiles occupied before, for :meth:`finish`. ``mvp``: the camera's row-major matrix;
        ``size_scale``: sprite diameter in pixels at clip w = 1.

        The drawing is split in two parts of the image rows (at a tile row, about half the
        particles in each), the upper one on a second thread (Numba holds no GIL): each
        part draws the particles that reach it, clipped to its rows, so the picture is
        the one a single pass draws.
        """
        previous = self.tiles.copy()
        n = x.shape[0]
        if self._projected is None or self._projected[0].shape[0] < n:
            cap = max(1024, int(n * 1.25))
            self._projected = (np.empty(cap, np.float32), np.empty(cap, np.float32), np.empty(cap, np.float32),
                               np.empty(cap, np.float32), np.empty(cap, np.int64))
        sx, sy, sz, sr, order = (a[:n] for a in self._projected)
        _, rmax = project_spheres(x, np.ascontiguousarray(mvp, dtype=np.float64), self.width, self.height,
                                  float(size_scale), float(max_size), sx, sy, sz, sr, order, self._band_start)
        lo, hi = float(value_range[0]), float(value_range[1])
        args = (self.image, self.depth, self.tiles, self.static_image, self.static_depth, self.static_tiles)
        rest = (values, lo, hi, lut, sx, sy, sz, sr, order, self._band_start, rmax)
        rows = self.tiles.shape[0]
        # the tile row that halves the particles (by their centres' bands)
        band = int(np.searchsorted(self._band_start, 0.5 * self._band_start[-1]))
        split = min(max(int(round(band * BAND / TILE)), 1), rows - 1)
        if self.threads < 2 or rows < 2:
            draw_spheres(*args, 0, rows, *rest)
            return previous
        if self._pool is None:
            self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="viewer-splat-rows")
        upper = self._pool.submit(draw_spheres, *args, split, rows, *rest)
        try:
            draw_spheres(*args, 0, split, *rest)
        finally:
            upper.result()
        return previous


def tile_grid(width: int, height: int) -> tuple[int, int]:
    """(rows, columns) of TILE x TILE tiles covering a width x height image."""
    return -(-int(height) // TILE), -(-int(width) // TILE)
