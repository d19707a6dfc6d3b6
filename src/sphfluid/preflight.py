"""The pre-flight estimate: particles, memory, disk per frame and steps, before anything is built.

    est = sphfluid.preflight.estimate(scene, params, formats=["npz"], end_time=2.0)
    print(est.summary())            # or: sphfluid run SCENE --dry-run
    est.check()                     # PreflightError if it does not fit in memory

Every run goes through it: ``sphfluid run`` prints it and refuses (exit 2) a run whose
memory estimate exceeds the memory available, naming a ``particle_spacing`` that fits;
:class:`sphfluid.Simulation` checks the memory before it makes any particle (the API and
the viewer's rebuild), so a spacing far too fine stops with that advice instead of
growing until a MemoryError.

The model (bytes the run holds; figures checked against a built simulation by
tests/test_preflight.py):

* fluid particles: counted from the block geometry (:func:`sphfluid.scenes.sampling.count_fluid`,
  no particles allocated). Each holds the state (x, v, a: dim float64; rho, p, mass:
  float64; id: int64), the neighbour table row (int32 x its width: the default 48 in 2D,
  112 in 3D, or 1.25 x the neighbours within the support radius h plus 4 where that is
  more, as :class:`sphfluid.neighbors.NeighborGrid` grows it), the grid's own per-particle
  arrays (cell id, slot, a sorted copy of x), and the solver's buffers
  (:data:`SOLVER_BYTES`: scratch x/v/a, solver fields, the pair caches, which scale with
  the neighbour count, so with (h/dx)^dim);
* boundary particles (wcsph, pcisph, dfsph, deltasph: Akinci et al. 2012): 2.2 layers of spacing dx
  for every two the sampler lays (ceil(h / dx): 2 at h = 2 dx, 3 for deltasph's 3 dx)
  over the walls' and obstacles' surfaces (the sampler's layers and edges, measured), each
  :data:`BOUNDARY_BYTES`;
* the neighbour grid's cells (int64 per cell of size h over the domain, ghost layer included);
* a transient of :data:`SAMPLING_COPIES` position arrays while the lattice is made.

Available memory: psutil's ``available`` if installed, else ``MemAvailable`` from
/proc/meminfo, lowered to the limit minus the usage of this process's cgroup (or a parent)
where one is set (cgroup v2 ``memory.max``, v1 ``memory.limit_in_bytes``). A run is refused when its estimate
exceeds :data:`USABLE_FRACTION` of that.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from . import solvers as _solvers
from .params import Params
from .scenes.sampling import count_fluid

#: bytes per fluid particle that each solver's own arrays hold at smoothing_ratio 2
#: (scratch, solver fields, pair caches), per dimension; counted from the NumPy arrays of a
#: built dam break after two steps (tests/test_preflight.py recounts them)
SOLVER_BYTES = {
    "muller2003": {2: 80, 3: 100},
    "wcsph": {2: 260, 3: 640},
    "pcisph": {2: 500, 3: 1280},
    "dfsph": {2: 560, 3: 1700},
}
#: fallback for a solver not in the table (the largest, so an estimate errs high)
DEFAULT_SOLVER_BYTES = {2: 560, 3: 1700}
#: bytes per boundary particle (positions, volumes, normals, its grid and candidate lists)
BOUNDARY_BYTES = 400
#: boundary particles per dx^(dim-1) of wall surface for two sampled layers (h = 2 dx), edges and corners
#: included; the estimate scales it by the ceil(h / dx) layers the sampler lays
BOUNDARY_LAYERS = 2.2
#: solvers without boundary particles (the thesis' model reflects particles at the walls)
NO_BOUNDARY_PARTICLES = ("muller2003",)
#: position-sized temporaries alive while the lattice is sampled (sites, masks, sort keys)
SAMPLING_COPIES = 4
#: the default neighbour-table widths of NeighborGrid
DEFAULT_WIDTH = {2: 48, 3: 112}
#: a run may use this fraction of the available memory (the rest: Python, Numba, the OS)
USABLE_FRACTION = 0.8
#: per-frame bytes of the image formats (960 px wide frames; typical, content dependent)
IMAGE_FRAME_BYTES = {"mp4": 60_000, "gif": 250_000}
#: a reconstructed surface mesh, per fluid particle and frame (typical)
SURFACE_BYTES = 60


class PreflightError(ValueError):
    """The run does not fit: ``key`` is the parameter to change, ``reason`` says to what."""

    def __init__(self, source: str, key: str, reason: str, estimate: "Estimate | None" = None):
        super().__init__(f"{source}: {key}: {reason}")
        self.source, self.key, self.reason, self.estimate = source, key, reason, estimate


@dataclass(frozen=True)
class Estimate:
    """What a run will take; :meth:`summary` says it in a few lines."""

    dim: int
    solver: str
    particle_spacing: float
    particles: int
    boundary_particles: int
    neighbour_width: int
    bytes_per_particle: float
    memory_bytes: int
    available_bytes: int | None
    frame_bytes: dict = field(default_factory=dict)  # format -> bytes per frame
    frames: int | None = None
    steps: int | None = None
    steps_are_minimum: bool = False  # an adaptive (CFL) solver may take more
    clip_warnings: tuple = ()

    @property
    def disk_bytes(self) -> int | None:
        if self.frames is None:
            return None
        return int(sum(self.frame_bytes.values()) * self.frames)

    @property
    def fits(self) -> bool:
        return self.available_bytes is None or self.memory_bytes <= USABLE_FRACTION * self.available_bytes

    def lines(self) -> list[str]:
        out = [f"particles: {self.particles:,} fluid"
               + (f" + {self.boundary_particles:,} boundary" if self.boundary_particles else "")
               + f" (particle_spacing = {self.particle_spacing:g} m, {self.dim}D, {self.solver})"]
        avail = "" if self.available_bytes is None else f" of {_size(self.available_bytes)} available"
        out.append(f"memory: about {_size(self.memory_bytes)}{avail} "
                   f"({self.bytes_per_particle:.0f} bytes per fluid particle, neighbour table "
                   f"{self.neighbour_width} wide)")
        if self.frame_bytes:
            per = ", ".join(f"{k} {_size(v)}" for k, v in self.frame_bytes.items())
            disk = f"; {self.frames} frames, about {_size(self.disk_bytes)} in all" if self.frames is not None else ""
            out.append(f"disk per frame: {per}{disk}")
        if self.steps is not None:
            out.append(f"steps: {'at least ' if self.steps_are_minimum else ''}{self.steps:,}"
                       + (" (the CFL condition may take smaller steps)" if self.steps_are_minimum else ""))
        return out

    def summary(self) -> str:
        return "\n".join(self.lines())

    def check(self, source: str = "<scene>") -> None:
        """PreflightError naming a particle_spacing that fits, if the memory estimate is too large."""
        if self.fits:
            return
        raise PreflightError(source, "particle_spacing",
                             f"particle_spacing = {self.particle_spacing:g} m needs about "
                             f"{_size(self.memory_bytes)} for {self.particles:,} particles, more than the "
                             f"{_size(USABLE_FRACTION * self.available_bytes)} a run may use "
                             f"({USABLE_FRACTION:.0%} of the {_size(self.available_bytes)} available); "
                             f"use particle_spacing >= "
                             f"{self._fitting_spacing():g}", self)

    def _fitting_spacing(self) -> float:
        """A round spacing whose estimate fits (memory scales about as dx^-dim)."""
        budget = USABLE_FRACTION * self.available_bytes
        dx = self.particle_spacing * (self.memory_bytes / budget) ** (1.0 / self.dim)
        return _round_up(dx * 1.05)


def _size(n: float | None) -> str:
    if n is None:
        return "?"
    for unit, scale in (("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n >= scale:
            return f"{n / scale:.3g} {unit}"
    return f"{int(n)} B"


def _round_up(x: float) -> float:
    """Up to two significant figures."""
    e = math.floor(math.log10(x))
    return math.ceil(x / 10 ** (e - 1)) * 10 ** (e - 1)


# --- available memory -------------------------------------------------------------------

def available_memory() -> int | None:
    """Bytes this process can still use (see the module docstring), or None if unknown."""
    avail = None
    try:
        import psutil  # noqa: PLC0415 - optional

        avail = int(psutil.virtual_memory().available)
    except Exception:  # noqa: BLE001 - not installed or not working: /proc
        avail = _meminfo_available()
    limit = _cgroup_room()
    if limit is not None:
        avail = limit if avail is None else min(avail, limit)
    return avail


def _meminfo_available(path: str = "/proc/meminfo") -> int | None:
    try:
        for line in Path(path).read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def _cgroup_room(root: str = "/sys/fs/cgroup", proc: str = "/proc/self/cgroup") -> int | None:
    """The tightest memory limit minus usage of this process's cgroup and its parents, or None.

    cgroup v2 (``0::/path`` in /proc/self/cgroup): ``memory.max`` and ``memory.current`` in
    ``root/path`` and each folder above it; v1 (``N:memory:/path``): ``memory.limit_in_bytes``
    and ``memory.usage_in_bytes`` under ``root/memory/path``. Inside a container the path may
    not exist under the mount; then the mount's own files count.
    """
    base = Path(root)
    places: list[tuple[Path, str, str]] = []
    try:
        lines = Path(proc).read_text().splitlines()
    except OSError:
        lines = []
    for line in lines:
        parts = line.split(":", 2)
        if len(parts) != 3:
            continue
        controllers, rel = parts[1].split(","), parts[2].lstrip("/")
        if parts[0] == "0" and parts[1] == "":
            places.append((base / rel, "memory.max", "memory.current"))
        elif "memory" in controllers:
            places.append((base / "memory" / rel, "memory.limit_in_bytes", "memory.usage_in_bytes"))
    places += [(base, "memory.max", "memory.current"),
               (base / "memory", "memory.limit_in_bytes", "memory.usage_in_bytes")]
    rooms = []
    for folder, limit_file, usage_file in places:
        while True:
            room = _room(folder / limit_file, folder / usage_file)
            if room is not None:
                rooms.append(room)
            if folder == base or folder == base / "memory" or base not in folder.parents:
                break
            folder = folder.parent
    return min(rooms) if rooms else None


def _room(limit_file: Path, usage_file: Path) -> int | None:
    try:
        text = limit_file.read_text().strip()
    except OSError:
        return None
    if not text.isdigit() or int(text) >= 1 << 60:  # "max", or v1's "no limit" (2^63 rounded to pages)
        return None
    try:
        usage = int(usage_file.read_text().strip())
    except (OSError, ValueError):
        usage = 0
    return max(int(text) - usage, 0)


# --- the estimate ---------------------------------------------------------------------------

def _surface(scene) -> float:
    """The wall and obstacle area (2D: length) that boundary particles cover."""
    lo, hi = scene.domain_lower, scene.domain_upper
    ext = [b - a for a, b in zip(lo, hi)]
    if scene.dim == 2:
        area = 2 * (ext[0] + ext[1])
    else:
        area = 2 * (ext[0] * ext[1] + ext[1] * ext[2] + ext[0] * ext[2])
    for ob in scene.obstacles:
        s = ob["shape"]
        if s == "box":
            e = [b - a for a, b in zip(ob["lower"], ob["upper"])]
            area += 2 * (e[0] + e[1]) if scene.dim == 2 else 2 * (e[0] * e[1] + e[1] * e[2] + e[0] * e[2])
        elif s in ("circle", "sphere"):
            r = ob["radius"]
            area += 2 * math.pi * r if scene.dim == 2 else 4 * math.pi * r * r
        elif s == "polygon":
            v = ob["vertices"]
            area += sum(math.dist(v[i], v[(i + 1) % len(v)]) for i in range(len(v)))
        elif s == "plane":
            area += max(ext[0] * ext[1], ext[1] * ext[2], ext[0] * ext[2])
    return area


def _frame_bytes(fmt: str, n: int, dim: int, solver_fields: int) -> int:
    scalars = 3 * dim + 4 + solver_fields  # x, v, a, rho, p, mass, id, the solver's own
    if fmt in ("npz", "hdf5"):
        return 8 * scalars * n + 2000
    if fmt == "vtk":  # 3-vectors (2D padded) + speed, base64 (4/3) of zlib (~0.8)
        return int(8 * (9 + 5 + solver_fields) * n * 4 / 3 * 0.8) + 2000
    if fmt == "ply":  # float32 columns, colour
        return (4 * (9 + 5 + solver_fields) + 4) * n + 500
    if fmt == "surface":
        return SURFACE_BYTES * n
    return IMAGE_FRAME_BYTES.get(fmt, 8 * scalars * n)


def estimate(scene, params=None, formats=None, end_time: float | None = None, steps: int | None = None,
             frame_rate: float | None = None, solver: str | None = None,
             available: int | None = -1) -> Estimate:
    """The estimate for ``scene`` with ``params`` (default: the scene's), without building anything.

    ``formats`` (default: the scene's), ``end_time`` or ``steps`` (default: the scene's
    end time) and ``frame_rate`` (default: the scene's) size the disk and the step count.
    ``available``: bytes of memory to compare with (default: measured now; None: no check).
    """
    solver = solver or (params.solver if params is not None else scene.solver)
    if params is None:
        params = Params(scene.dim, scene.parameters, solver)
    dim = scene.dim
    dx = float(params.particle_spacing)
    h = float(params.support_radius)
    n, reports = count_fluid(scene, dx)

    ball = math.pi * (h / dx) ** 2 if dim == 2 else 4.0 / 3.0 * math.pi * (h / dx) ** 3
    width = max(DEFAULT_WIDTH[dim], int(1.25 * ball * 1.1) + 4)  # 10 % compression before it grows
    ball_default = math.pi * 4.0 if dim == 2 else 4.0 / 3.0 * math.pi * 8.0  # smoothing_ratio 2
    solver_bytes = SOLVER_BYTES.get(solver, DEFAULT_SOLVER_BYTES)[dim] * max(1.0, ball / ball_default)
    state = 8 * (3 * dim + 3) + 8
    grid = 4 * width + 4 + 8 + 8 + 8 * dim
    per_particle = state + grid + solver_bytes
    # the sampler lays ceil(h / dx) layers (boundary/particles.make_boundary); BOUNDARY_LAYERS is for two
    sampled_layers = max(1, math.ceil(h / dx - 1e-9))
    nb = 0 if solver in NO_BOUNDARY_PARTICLES else int(BOUNDARY_LAYERS * sampled_layers / 2.0 * _surface(scene)
                                                       / dx ** (dim - 1))
    cells = 1
    for a, b in zip(scene.domain_lower, scene.domain_upper):
        cells *= int(math.ceil((b - a) / h)) + 2
    memory = int(n * per_particle + nb * BOUNDARY_BYTES + 8 * cells + SAMPLING_COPIES * 8 * dim * n)

    fmts = list(formats) if formats else list(scene.formats)
    solver_fields = 0 if solver in NO_BOUNDARY_PARTICLES else 2
    frame_bytes = {f: _frame_bytes(f, n, dim, solver_fields) for f in fmts}
    rate = float(frame_rate if frame_rate is not None else scene.frame_rate)
    dt = float(params.time_step)
    adaptive = _solvers.get(solver).adaptive_step if solver in _solvers.names() else False
    if steps is not None:
        n_steps, minimum = int(steps), False
        frames = int(steps * dt * rate) + 2  # the first frame, those due, the last step's
    else:
        t = float(end_time if end_time is not None else scene.end_time)
        n_steps, minimum = int(math.ceil(t / dt - 1e-9)), adaptive
        frames = int(math.floor(t * rate + 1e-9)) + 1
    avail = available_memory() if available == -1 else available
    warnings = tuple(w for w in (r.warning(dx) for r in reports) if w)
    return Estimate(dim=dim, solver=solver, particle_spacing=dx, particles=n, boundary_particles=nb,
                    neighbour_width=width, bytes_per_particle=per_particle, memory_bytes=memory,
                    available_bytes=avail, frame_bytes=frame_bytes, frames=frames, steps=n_steps,
                    steps_are_minimum=minimum, clip_warnings=warnings)
