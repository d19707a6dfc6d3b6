"""Jupyter helpers: one call to watch a simulation or a finished run inline.

    import sphfluid
    from sphfluid.notebook import animate
    sim = sphfluid.Simulation.from_scene("dam-break", dim=2, particle_spacing=0.02)
    animate(sim, until=1.0)                    # steps the simulation, one picture per frame time
    animate(sphfluid.load_run("runs/mine"))    # the frames a run folder holds

The pictures are the headless renderer's (sphfluid/io/render.py: particles coloured by
speed, OpenGL off-screen or NumPy splatting), the same as the run's mp4. The result is an
:class:`Animation`, which Jupyter shows through its ``_repr_html_``: by default an
interactive player (matplotlib's ``to_jshtml``: frames as PNG, a slider; needs matplotlib,
the ``validate`` extra), or with ``format="mp4"`` an HTML5 ``<video>`` (H.264 through
imageio-ffmpeg, the ``io`` extra: a far smaller page for long runs). Nothing here needs
IPython.
"""

from __future__ import annotations

import base64
import math
import os
import tempfile
from pathlib import Path

import numpy as np

from .io.formats import frame_fields, speed
from .io.render import Renderer, image_size, speed_scale, speed_scale_for
from .params import Params
from .results import Run

FORMATS = ("jshtml", "mp4")


class Animation:
    """Rendered frames (``frames``: (h, w, 3) uint8 arrays, ``times``: simulated seconds) and
    their HTML; Jupyter displays it inline."""

    def __init__(self, frames: list[np.ndarray], times: list[float], fps: float,
                 format: str = "jshtml"):  # noqa: A002 - the user's word
        if format not in FORMATS:
            raise ValueError(f"format must be one of {', '.join(FORMATS)}, got {format!r}")
        if not frames:
            raise ValueError("nothing to animate: no frames")
        self.frames, self.times, self.fps, self.format = frames, times, float(fps), format
        self._html: str | None = None

    @property
    def html(self) -> str:
        if self._html is None:
            make = _jshtml if self.format == "jshtml" else _video_tag
            self._html = make(self.frames, self.fps)
        return self._html

    def _repr_html_(self) -> str:
        return self.html

    def __repr__(self) -> str:
        return f"<Animation: {len(self.frames)} frames, {self.fps:g} fps, t = {self.times[0]:.4g} .. {self.times[-1]:.4g} s>"


def _jshtml(frames, fps: float) -> str:
    import matplotlib.pyplot as plt  # noqa: PLC0415 - matplotlib: optional, only the gif/html path
    from matplotlib import animation  # noqa: PLC0415 - matplotlib: optional

    h, w = frames[0].shape[:2]
    dpi = 100
    fig = plt.figure(figsize=(w / dpi, h / dpi), dpi=dpi)
    ax = fig.add_axes((0, 0, 1, 1))
    ax.set_axis_off()
    im = ax.imshow(frames[0], interpolation="nearest")

    def show(k):
        im.set_data(frames[k])
        return (im,)

    anim = animation.FuncAnimation(fig, show, frames=len(frames), interval=1000.0 / fps, blit=True)
    try:
        return anim.to_jshtml(fps=fps, default_mode="once")
    finally:
        plt.close(fig)


def _video_tag(frames, fps: float) -> str:
    import imageio_ffmpeg  # noqa: PLC0415 - imageio-ffmpeg: the video extra

    h, w = frames[0].shape[:2]
    fd, name = tempfile.mkstemp(suffix=".mp4")
    os.close(fd)
    try:
        gen = imageio_ffmpeg.write_frames(name, (w, h), fps=fps, codec="libx264", pix_fmt_in="rgb24",
                                          pix_fmt_out="yuv420p", quality=7, macro_block_size=16,
                                          ffmpeg_log_level="error")
        gen.send(None)
        for img in frames:
            gen.send(np.ascontiguousarray(img))
        gen.close()
        data = base64.b64encode(Path(name).read_bytes()).decode("ascii")
    finally:
        Path(name).unlink(missing_ok=True)
    return (f'<video controls autoplay loop muted width="{w}" height="{h}">'
            f'<source type="video/mp4" src="data:video/mp4;base64,{data}"></video>')


def animate(source, until: float | None = None, frame_rate: float | None = None, width: int = 480,
            format: str = "jshtml", backend: str = "auto", max_frames: int = 300) -> Animation:  # noqa: A002
    """An inline animation of a :class:`~sphfluid.Simulation` or of a run read by :func:`sphfluid.load_run`.

    A simulation is stepped from its current time to ``until`` (default: the scene's end
    time), with a picture at every 1 / ``frame_rate`` simulated seconds (default: the
    scene's ``[output] frame_rate``; the steps land exactly on those times). A run shows
    its frames (every k-th, so that at most ``max_frames`` remain). Playback is real time.
    """

    if format not in FORMATS:
        raise ValueError(f"format must be one of {', '.join(FORMATS)}, got {format!r}")
    if isinstance(source, Run):
        scene = source.scene
        frames_in = source.frames
        if len(frames_in) == 0:
            raise ValueError(f"{source.path} holds no frames to animate")
        stride = max(1, math.ceil(len(frames_in) / max_frames))
        picked = [frames_in[k] for k in range(0, len(frames_in), stride)]
        params = Params(scene.dim, scene.parameters, scene.solver)  # the run's values, defaults filled in
        spacing, gravity = params.particle_spacing, params.gravity
        renderer = Renderer(scene.dim, scene.domain_lower, scene.domain_upper,
                            image_size(scene.dim, scene.domain_lower, scene.domain_upper, width), 0.5 * spacing,
                            geometry=scene.geometry(), backend=backend)
        scale = speed_scale_for(gravity, scene.domain_lower, scene.domain_upper, picked[0].velocity)
        images, times = [], []
        for f in picked:
            v = f.velocity
            images.append(renderer.render(f.positions, np.sqrt(np.einsum("ij,ij->i", v, v)) / scale))
            times.append(f.time)
        gaps = np.diff(times)
        fps = 1.0 / float(np.median(gaps)) if gaps.size and np.median(gaps) > 0 else float(scene.frame_rate)
        return Animation(images, times, min(max(fps, 1.0), 60.0), format)
    return _animate_simulation(source, until, frame_rate, width, format, backend, max_frames)


def _animate_simulation(sim, until, frame_rate, width, format, backend, max_frames):  # noqa: A002

    until = float(sim.scene.end_time if until is None else until)
    rate = float(frame_rate or sim.scene.frame_rate)
    if not (rate > 0 and math.isfinite(rate)):
        raise ValueError(f"frame_rate must be a positive number, got {rate!r}")
    n = int(math.floor((until - sim.time) * rate + 1e-9))
    if n + 1 > max_frames:
        raise ValueError(f"{n + 1} frames from t = {sim.time:g} s to {until:g} s at {rate:g} per second: more than "
                         f"max_frames = {max_frames}; lower frame_rate or raise max_frames")
    renderer = Renderer(sim.dim, sim.scene.domain_lower, sim.scene.domain_upper,
                        image_size(sim.dim, sim.scene.domain_lower, sim.scene.domain_upper, width),
                        0.5 * sim.params.particle_spacing, geometry=sim.geometry, backend=backend)
    scale = speed_scale(sim)
    start = sim.time

    def picture():
        f = frame_fields(sim)
        return renderer.render(f["x"], speed(f) / scale)

    images, times = [picture()], [sim.time]
    targets = [start + k / rate for k in range(1, n + 1)]
    if not targets or targets[-1] < until - 1e-12:
        targets.append(until)
    for t in targets:
        while sim.time < t:
            sim.step(until=t)
        images.append(picture())
        times.append(sim.time)
    return Animation(images, times, min(max(rate, 1.0), 60.0), format)
