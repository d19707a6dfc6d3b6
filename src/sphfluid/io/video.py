"""Videos rendered headless: ``movie.mp4`` (H.264 through imageio-ffmpeg) and ``movie.gif`` (Pillow).

Each output frame is drawn by :mod:`sphfluid.io.render` (off-screen EGL, or NumPy
splatting where no GL works; particles coloured by speed) and stored as a PNG in a
hidden frame folder (``.movie-mp4/frame_00042.png``, atomically like every frame).
:meth:`close` encodes the frames in index order into the video, under a temporary
name that is renamed into place, then removes the frame folder. So a killed run keeps
its rendered frames, a resumed run re-renders only from its resume index on, and a
video file on disk is always complete. An interrupted run (Ctrl-C) calls :meth:`suspend`
instead of :meth:`close`: the movie so far is encoded and the frames are kept for a resume.
Playback is in real time: the video's frame
rate is one over the simulated time between frames (the median over the frames this
process wrote; the scene's ``frame_rate`` if it wrote fewer than two), kept within 1-60
frames per second (1-50 for GIF, whose players allow no shorter frame than 20 ms).

Environment: ``SPHFLUID_RENDER=numpy`` skips OpenGL.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import imageio.v3 as iio
import numpy as np

from .formats import OutputError, atomic_file, ensure_dir, frame_fields, os_reason, speed
from .render import Renderer, image_size, speed_scale


class _VideoWriter:
    """Render every frame to a PNG; encode them all at close."""

    suffix = ""
    width = 960

    def __init__(self, run_dir: Path, sim, backend: str = "auto"):
        self.run_dir = ensure_dir(Path(run_dir))
        self.path = self.run_dir / f"movie.{self.suffix}"
        self.frames_dir = ensure_dir(self.run_dir / f".movie-{self.suffix}")
        self.scene_rate = float(sim.scene.frame_rate)
        self.times: list[float] = []
        size = image_size(sim.dim, sim.scene.domain_lower, sim.scene.domain_upper, self.width)
        self.renderer = Renderer(sim.dim, sim.scene.domain_lower, sim.scene.domain_upper, size,
                                 radius=0.5 * sim.params.particle_spacing, geometry=sim.geometry, backend=backend)
        self.scale = speed_scale(sim)
        self._fresh = True

    def _frame_files(self) -> list[tuple[int, Path]]:
        out = []
        for p in self.frames_dir.glob("frame_*.png"):
            digits = p.stem[6:]
            if digits.isdigit():
                out.append((int(digits), p))
        return sorted(out)

    def write(self, index: int, sim) -> None:
        if self._fresh:  # a resumed run: frames from `index` on are rendered again
            for k, p in self._frame_files():
                if k >= index:
                    p.unlink(missing_ok=True)
            self._fresh = False
        self.times.append(float(sim.state.time))
        f = frame_fields(sim)
        img = self.renderer.render(f["x"], speed(f) / self.scale)
        with atomic_file(self.frames_dir / f"frame_{index:05d}.png") as tmp:
            iio.imwrite(tmp, img, extension=".png")

    max_fps = 60.0

    @property
    def fps(self) -> float:
        """Real-time playback: frames per simulated second, clamped to what players show."""
        gaps = np.diff(self.times)
        gaps = gaps[gaps > 0]
        rate = 1.0 / float(np.median(gaps)) if gaps.size else self.scene_rate
        return float(min(max(rate, 1.0), self.max_fps))

    def _images(self, files):
        for _, p in files:
            yield np.asarray(iio.imread(p))[..., :3]

    def close(self, sim) -> None:
        files = self._frame_files()
        if not files:
            return
        with atomic_file(self.path) as tmp:
            self._encode(tmp, files)
        try:
            shutil.rmtree(self.frames_dir)
        except OSError as exc:
            raise OutputError(self.frames_dir, os_reason(exc)) from exc

    def suspend(self, sim) -> None:
        """An interrupted run that may be resumed: encode the movie so far, but keep the
        rendered frames, so that ``sphfluid resume`` makes the whole movie at its close."""
        files = self._frame_files()
        if files:
            with atomic_file(self.path) as tmp:
                self._encode(tmp, files)

    def _encode(self, tmp: Path, files) -> None:  # pragma: no cover - subclasses
        raise NotImplementedError


class Mp4Writer(_VideoWriter):
    suffix = "mp4"
    width = 960

    def _encode(self, tmp: Path, files) -> None:
        import imageio_ffmpeg  # noqa: PLC0415 - imageio-ffmpeg: the video extra

        h, w = self.renderer.size[1], self.renderer.size[0]
        gen = imageio_ffmpeg.write_frames(str(tmp), (w, h), fps=self.fps, codec="libx264",
                                          pix_fmt_in="rgb24", pix_fmt_out="yuv420p", quality=7,
                                          macro_block_size=16, ffmpeg_log_level="error")
        gen.send(None)
        try:
            for img in self._images(files):
                gen.send(np.ascontiguousarray(img))
        finally:
            gen.close()


class GifWriter(_VideoWriter):
    suffix = "gif"
    width = 480
    max_fps = 50.0

    def _encode(self, tmp: Path, files) -> None:
        from PIL import Image  # noqa: PLC0415 - Pillow: the gif extra

        duration = int(round(1000.0 / self.fps))  # ms per frame
        frames = (Image.fromarray(img).quantize(colors=255, method=Image.Quantize.MEDIANCUT)
                  for img in self._images(files))
        first = next(frames)
        first.save(tmp, format="GIF", save_all=True, append_images=frames, duration=duration, loop=0)
