"""Frame composition on software OpenGL: repaint what changed, keep the rest of the last frame.

On Mesa's software rasteriser (llvmpipe) every drawn pixel costs CPU time: a full
redraw of the 1280 x 800 window (the panels' ~3 000 ImGui triangles, the fluid
view's background, the particles) was most of a frame at 10 000 particles. But
there the back buffer keeps its pixels across a buffer swap (the swap copies it to
the window), so a frame only has to repaint what differs from the last one:

* the panels (every ImGui window's draw list) are skipped when their draw lists are
  byte for byte those of the last frame (the live figures in them refresh a few
  times a second, see controller.PanelFigures), and none of them reaches into the
  fluid view; a window that changed is drawn again alone, in its rectangle cleared,
  when nothing else draws there (the Stats window, twice a second);
* in the fluid view, the particle image (splat.py; in 3D the sphere image, while the
  camera stands still) repaints only its tiles that held particles last frame or hold
  them now (walls and obstacles included, from the renderer's static layer; in 3D from
  the wall picture the image starts from), and the overlay (colour bar, title, cursor circle)
  is drawn again only where it changed or was repainted under (overlay.py).

Everything else forces a full frame (one clear of the whole window, which llvmpipe
does as a fill, and everything drawn): the first frame, a resized window or view,
a camera or display change that moves the walls, a panel that changed or floats
over the view, a font texture update, GPU rendering (GL points). And the keeping itself is
checked every frame: a sentinel pixel in the window's bottom-left corner, written
just before each swap in one of two colours that differ by one step of blue, must
read back at the start of the next frame as written; where a driver does not
preserve the back buffer (page flipping on a GPU, a reallocated buffer after a
resize) it does not, and the frame is drawn in full. After repeated misses the
keeping is switched off until the window closes.

The module reads the windows' draw lists through imgui_bundle's buffer addresses
(vertex layout ImDrawVert: pos 2 x f32, uv 2 x f32, colour u32; indices
ImVector_uint), before ImGui's Render(); nothing here is drawn, the caller (app.py)
does the drawing.
"""

from __future__ import annotations

import ctypes
import math
from dataclasses import dataclass

import numba as nb
import numpy as np

from .splat import TILE

IM_DRAW_VERT = np.dtype([("pos", "<f4", 2), ("uv", "<f4", 2), ("col", "<u4")])
BACKGROUND_LIST = "##Background"     # ImGui's per-viewport background draw list (our overlay)
FOREGROUND_LIST = "##Foreground"
SENTINEL_MISSES_TO_GIVE_UP = 5       # consecutive frames whose sentinel did not survive the swap


def _bytes(address: int, size: int) -> bytes:
    return ctypes.string_at(address, size) if size > 0 else b""


def _index_dtype(draw_list) -> np.dtype:
    # imgui_bundle builds ImGui with 32-bit indices (ImVector_ImDrawIdx = ImVector_uint)
    return np.dtype("<u2") if "short" in type(draw_list.idx_buffer).__name__ else np.dtype("<u4")


def list_signature(draw_list) -> bytes:
    """Everything a draw list draws with: vertices, indices and each command's clip, texture and range."""
    parts = [_bytes(draw_list.vtx_buffer.data_address(), draw_list.vtx_buffer.size() * IM_DRAW_VERT.itemsize),
             _bytes(draw_list.idx_buffer.data_address(),
                    draw_list.idx_buffer.size() * _index_dtype(draw_list).itemsize)]
    cmds = draw_list.cmd_buffer
    for i in range(cmds.size()):
        c = cmds[i]
        r = c.clip_rect
        parts.append(repr((r.x, r.y, r.z, r.w, _texture_key(c), c.vtx_offset, c.idx_offset, c.elem_count)).encode())
    return b"|".join(parts)


def _texture_key(cmd):
    """What a command samples: ImGui's texture object (its GL name may not exist yet on the first frames)."""
    ref = cmd.tex_ref
    data = ref._tex_data
    return (ref._tex_id, None if data is None else (data.unique_id, data.width, data.height))


def list_bounds(draw_list) -> tuple[float, float, float, float] | None:
    """The box (x0, y0, x1, y1) around all of a draw list's vertices, or None when it is empty."""
    nv = draw_list.vtx_buffer.size()
    if nv == 0:
        return None
    pos = np.frombuffer(_bytes(draw_list.vtx_buffer.data_address(), nv * IM_DRAW_VERT.itemsize), IM_DRAW_VERT)["pos"]
    lo, hi = pos.min(axis=0), pos.max(axis=0)
    return float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])


def list_triangle_boxes(draw_list) -> np.ndarray:
    """(k, 4) pixel boxes (x0, y0, x1, y1; ImGui's coordinates, y down) of each triangle, clipped by its command's clip rect."""
    nv = draw_list.vtx_buffer.size()
    if nv == 0:
        return np.zeros((0, 4))
    verts = np.frombuffer(_bytes(draw_list.vtx_buffer.data_address(), nv * IM_DRAW_VERT.itemsize), IM_DRAW_VERT)
    idt = _index_dtype(draw_list)
    idx = np.frombuffer(_bytes(draw_list.idx_buffer.data_address(), draw_list.idx_buffer.size() * idt.itemsize), idt)
    boxes = []
    cmds = draw_list.cmd_buffer
    for i in range(cmds.size()):
        c = cmds[i]
        if c.elem_count == 0:
            continue
        tri = idx[c.idx_offset: c.idx_offset + c.elem_count].astype(np.int64).reshape(-1, 3) + c.vtx_offset
        p = verts["pos"][tri]                       # (t, 3, 2)
        lo, hi = p.min(axis=1), p.max(axis=1)
        r = c.clip_rect
        b = np.column_stack([np.maximum(lo[:, 0], r.x), np.maximum(lo[:, 1], r.y),
                             np.minimum(hi[:, 0], r.z), np.minimum(hi[:, 1], r.w)])
        boxes.append(b[(b[:, 2] > b[:, 0]) & (b[:, 3] > b[:, 1])])
    return np.concatenate(boxes) if boxes else np.zeros((0, 4))


@dataclass
class FramePlan:
    """What this frame draws (decided after ImGui has built it, before anything is drawn)."""

    full: bool                         # clear the whole window and draw everything
    keep_panels: bool                  # the window draw lists are the last frame's: do not draw them
    reason: str = ""                   # why a full frame (the tests and the benchmark read it)
    redraw: tuple[str, ...] = ()       # windows drawn again (the others kept), each in its cleared rect
    clear_rects: tuple = ()            # those rects, (x, y, w, h) ImGui pixels


class Compositor:
    """Decides, frame by frame, whether the last frame's pixels can be kept, and which."""

    def __init__(self, enabled: bool):
        self.enabled = enabled
        self._view_key = None
        self._signatures: dict[str, bytes] = {}  # window name -> its draw list's signature, last frame
        self._layout = None                      # the windows, their rects, the display, last frame
        self._boxes: dict = {}                   # window name -> (signature, its triangle boxes)
        self._sentinel_written: tuple[int, int, int] | None = None
        self._sentinel_ok = False
        self._misses = 0
        self.frames_kept = 0         # frames that were not full ones (statistics)
        self.frames_full = 0
        self.last_plan: FramePlan | None = None

    def invalidate(self) -> None:
        """Make the next frame a full one (as if the last frame's pixels were lost)."""
        self._sentinel_ok = False
        self._layout = None

    # --- the sentinel ---------------------------------------------------------------
    @staticmethod
    def sentinel_color(frame: int, background) -> tuple[int, int, int]:
        """The corner pixel's colour for a frame: the background, one step bluer on odd frames."""
        r, g, b = (round(c * 255) for c in background[:3])
        return r, g, (b + frame % 2) if b < 255 else (b - frame % 2)

    def sentinel_written(self, rgb) -> None:
        self._sentinel_written = tuple(int(v) for v in rgb)

    def sentinel_read(self, rgb) -> bool:
        """The corner pixel as read at the start of a frame: did the last frame's pixels survive the swap?"""
        if not self.enabled:
            return False
        ok = self._sentinel_written is not None and tuple(int(v) for v in rgb) == self._sentinel_written
        self._sentinel_ok = ok and self._layout is not None
        if ok:
            self._misses = 0
        elif self._sentinel_written is not None:
            self._misses += 1
            if self._misses >= SENTINEL_MISSES_TO_GIVE_UP:
                self.enabled = False   # this driver does not keep the back buffer: full frames from now on
        return ok

    # --- the plan -------------------------------------------------------------------
    def plan(self, frame: ImGuiFrame, view_rect_px, tile_grid, view_key, must_redraw: str = "") -> FramePlan:
        """Decide this frame from ImGui's draw lists (``frame``, see :func:`imgui_frame`).

        view_rect_px: the fluid view (x, y, w, h) in ImGui's pixel coordinates (y down),
        or None when no view is drawn; tile_grid: (rows, cols) of the particle image's
        tiles, or None when the view is not drawn from tiles (GL points);
        view_key: anything whose change moves what the view shows besides the
        particles (view size, camera, walls, display settings). The overlay is drawn
        after this decision (overlay.py), so the background draw list is still empty
        here; anything in it or in the foreground list was drawn by someone else.
        must_redraw: a reason the caller knows for a full frame (e.g. ImGui's own mouse
        cursor over the panels).
        """
        scale = frame.scale
        signatures = {name: list_signature(dl) for name, dl in frame.windows}
        layout = (tuple(name for name, _ in frame.windows), tuple(frame.rects.get(n) for n, _ in frame.windows),
                  frame.display_size, scale)
        boxes = {}
        for name, dl in frame.windows:  # each list's triangle boxes, kept while its list is unchanged
            known = self._boxes.get(name)
            boxes[name] = known[1] if known is not None and known[0] == signatures[name] else list_triangle_boxes(dl)
        windows_in_view = view_rect_px is not None and any(_reaches(b, view_rect_px) for b in boxes.values())
        changed = [n for n, _ in frame.windows if self._signatures.get(n) != signatures[n]]
        foreign = any(dl.vtx_buffer.size() for _, dl in frame.overlays)
        redraw: tuple[str, ...] = ()
        if not self.enabled:
            reason = "keeping off"
        elif not self._sentinel_ok:
            reason = "last frame's pixels not kept"
        elif tile_grid is None or view_rect_px is None:
            reason = "view not drawn from tiles"
        elif view_key != self._view_key:
            reason = "view changed"
        elif layout != self._layout:
            reason = "panels changed"
        elif windows_in_view:
            reason = "a window over the view"
        elif foreign:
            reason = "something else drew over the window"  # e.g. a docking preview
        elif frame.textures_pending:
            reason = "texture update"
        elif must_redraw:
            reason = must_redraw
        elif changed and (clear := self._redraw_rects(changed, boxes, view_rect_px)) is None:
            reason = "panels changed"
        else:
            reason = ""
            redraw = tuple(changed)
        full = bool(reason)
        plan = FramePlan(full=full, keep_panels=not full, reason=reason, redraw=redraw,
                         clear_rects=tuple(clear) if redraw else ())
        self._signatures = signatures
        self._layout = layout
        self._boxes = {name: (signatures[name], boxes[name]) for name in boxes}
        self._view_key = view_key
        if full:
            self.frames_full += 1
        else:
            self.frames_kept += 1
        self.last_plan = plan
        return plan

    def _redraw_rects(self, changed, boxes, view_rect_px) -> list | None:
        """The rectangles to clear so that the changed windows can be drawn again alone, or None.

        A window's rectangle is the box around what its draw list draws now and drew last
        frame (its background is transparent: the rest is the window's clear colour);
        no other window may draw inside it, and it must lie beside the view.
        """
        out = []
        for name in changed:
            old = self._boxes.get(name)
            if old is None:
                return None
            both = np.concatenate([boxes[name], old[1]])
            if not len(both):
                continue
            x0, y0 = np.floor(both[:, 0].min()) - 1.0, np.floor(both[:, 1].min()) - 1.0
            x1, y1 = np.ceil(both[:, 2].max()) + 1.0, np.ceil(both[:, 3].max()) + 1.0
            rect = (float(x0), float(y0), float(x1 - x0), float(y1 - y0))
            if _reaches(np.array([[x0, y0, x1, y1]]), view_rect_px):
                return None
            if any(other not in changed and _reaches(b, rect) for other, b in boxes.items()):
                return None
            out.append(rect)
        return out

    @staticmethod
    def strip(frame: ImGuiFrame, keep=()) -> None:
        """Empty every window's draw list but those in ``keep``, so ImGui's back end draws only
        those and the overlay this frame. Done before ImGui's Render(), which then leaves
        empty lists out of the draw data."""
        for name, dl in frame.windows:
            if name not in keep:
                dl.cmd_buffer.clear()


@dataclass
class ImGuiFrame:
    """The draw lists of the frame being built, read before ImGui's Render() (see imgui_frame)."""

    windows: list          # (name, ImDrawList) of every visible window (panels, popups, tooltips)
    rects: dict            # window name -> (x, y, w, h) in ImGui pixels
    overlays: list         # (name, ImDrawList): the viewport's background (our overlay) and foreground lists
    display_size: tuple[float, float]
    scale: float           # framebuffer pixels per ImGui pixel
    textures_pending: bool  # a font or image texture still to be uploaded or updated


def imgui_frame() -> ImGuiFrame:
    """Collect this frame's draw lists from ImGui's context, as Render() would.

    Read in hello_imgui's before_imgui_render callback, before Render(): calling
    Render() from Python there instead would hold the GIL through the ImGui Test
    Engine's hooks, which hand over to the test coroutine, and deadlock.
    """
    from imgui_bundle import imgui  # the window libraries load with the window

    ctx = imgui.get_current_context()
    windows, rects = [], {}
    for w in ctx.windows:
        if w.active and not w.hidden and not w.is_fallback_window:
            windows.append((w.name, w.draw_list))
            rects[w.name] = (w.pos.x, w.pos.y, w.size.x, w.size.y)
    overlays = [(BACKGROUND_LIST, imgui.get_background_draw_list()),
                (FOREGROUND_LIST, imgui.get_foreground_draw_list())]
    io = imgui.get_io()
    pending = any(t.status != imgui.ImTextureStatus.ok for t in imgui.get_platform_io().textures)
    return ImGuiFrame(windows=windows, rects=rects, overlays=overlays,
                      display_size=(io.display_size.x, io.display_size.y),
                      scale=float(io.display_framebuffer_scale.y), textures_pending=pending)


def _reaches_view(draw_list, view_rect_px) -> bool:
    """Whether a draw list covers any pixel of the view."""
    x, y, w, h = view_rect_px
    bounds = list_bounds(draw_list)  # a cheap first test: the docked panels lie wholly beside the view
    if bounds is None or bounds[2] < x or bounds[0] > x + w or bounds[3] < y or bounds[1] > y + h:
        return False
    return _reaches(list_triangle_boxes(draw_list), view_rect_px)


def mark_tiles(mask: np.ndarray, boxes: np.ndarray, view_rect_px, scale: float = 1.0) -> bool:
    """Set the tiles (rows from the bottom, as the particle image's) that pixel boxes (y down) touch.

    Boxes and view_rect_px in ImGui pixels, tiles in framebuffer pixels (``scale`` of
    them per ImGui pixel). One pixel of margin on each side: anti-aliased edges reach
    half a pixel out. Returns whether any (widened) box reaches into the view.
    """
    if len(boxes) == 0:
        return False
    x, y, w, h = (float(v) for v in view_rect_px)
    return bool(_mark_tiles(mask, np.ascontiguousarray(boxes, dtype=np.float64), x, y, w, h, float(scale), TILE))


@nb.njit(cache=True, nogil=True)
def _mark_tiles(mask, boxes, x, y, w, h, scale, tile):  # pragma: no cover - compiled
    rows, cols = mask.shape
    hit = False
    for b in range(boxes.shape[0]):
        x0 = (boxes[b, 0] - 1.0 - x) * scale
        x1 = (boxes[b, 2] + 1.0 - x) * scale
        ybot = (y + h - (boxes[b, 3] + 1.0)) * scale   # distance from the view's bottom edge
        ytop = (y + h - (boxes[b, 1] - 1.0)) * scale
        if x1 <= 0.0 or x0 >= w * scale or ytop <= 0.0 or ybot >= h * scale:
            continue
        hit = True
        c0 = min(max(math.floor(x0 / tile), 0), cols - 1)
        c1 = min(max(math.floor((x1 - 1e-9) / tile), 0), cols - 1)
        r0 = min(max(math.floor(ybot / tile), 0), rows - 1)
        r1 = min(max(math.floor((ytop - 1e-9) / tile), 0), rows - 1)
        for r in range(r0, r1 + 1):
            for c in range(c0, c1 + 1):
                mask[r, c] = 1
    return hit


def _reaches(boxes: np.ndarray, view_rect_px) -> bool:
    """Whether any box covers a pixel centre of the view (the dock's splitter ends at its edge)."""
    if len(boxes) == 0:
        return False
    x, y, w, h = view_rect_px
    b = boxes
    return bool(np.any((b[:, 2] > x + 0.5) & (b[:, 0] < x + w - 0.5) & (b[:, 3] > y + 0.5) & (b[:, 1] < y + h - 0.5)))
