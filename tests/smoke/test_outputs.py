"""Output formats: every file read back with an independent reader.

VTK (.vtu and the .pvd) parsed with xml.etree and decoded here (meshio wrote them); PLY
through plyfile; HDF5 through h5py; MP4/GIF through imageio. Each writer gets the same
frames, whose fields (in particle-id order, plus a solver-owned scalar and vector set from the id) are recorded at write time and
compared with what comes back. Coarse particles (2D dx 0.05, 3D dx 0.06) keep it fast.
"""

from __future__ import annotations

import errno
import os
import subprocess
import sys
import tomllib
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

import sphfluid
from sphfluid.io import formats as F
from sphfluid.io import render

N_FRAMES = 3
STEPS_BETWEEN = 40


def _needs(fmt: str) -> None:
    if not F.available(fmt):
        pytest.skip(f"{fmt} needs {', '.join(F.requirements(fmt))}")


def make_sim(dim: int, solver: str | None = None) -> sphfluid.Simulation:
    sim = sphfluid.Simulation.from_scene("dam-break", dim=dim, particle_spacing=0.05 if dim == 2 else 0.06,
                                         solver=solver)
    # a parameter changed after the build must reach the exported scene
    sim.params.set("viscosity", 7.5)
    return sim


def tag_solver_fields(sim) -> None:
    """Solver-owned fields, derived from the particle id so the readers can check the order."""
    alpha = sim.state.add_field("alpha")
    alpha[:] = 0.5 * sim.state.id
    normal = sim.state.add_field("normal", width=sim.dim)
    normal[:] = sim.state.id[:, None] * np.arange(1, sim.dim + 1)[None, :]


def write_frames(sim, fmts, run_dir: Path, n_frames: int = N_FRAMES, first: int = 0, close: bool = True):
    """Write frames with fresh writers; return the fields and times recorded at each frame."""
    writers = {f: F.make(f, run_dir, sim) for f in fmts}
    recorded = []
    for i in range(first, first + n_frames):
        tag_solver_fields(sim)
        fields = F.frame_fields(sim)
        recorded.append({"time": sim.state.time, "step": sim.state.step, "index": i, **fields})
        for w in writers.values():
            w.write(i, sim)
        sim.run(steps=STEPS_BETWEEN)
    if close:
        for w in writers.values():
            w.close(sim)
    return recorded, writers


@pytest.fixture(scope="module", params=[2, 3], ids=["2d", "3d"])
def written(request, tmp_path_factory):
    """One run per dimension writing every per-frame format at once."""
    dim = request.param
    fmts = [f for f in ("npz", "vtk", "ply", "hdf5") if F.available(f)]
    run_dir = tmp_path_factory.mktemp(f"run{dim}d")
    sim = make_sim(dim)
    recorded, _ = write_frames(sim, fmts, run_dir)
    return {"dim": dim, "sim": sim, "dir": run_dir, "frames": recorded}


# --- registry --------------------------------------------------------------------------------

def test_registry_names_and_lazy_imports():
    assert F.names()[:1] == ["npz"]
    for name in ("vtk", "ply", "hdf5", "mp4", "gif", "surface"):
        assert name in F.names()
    with pytest.raises(KeyError, match="unknown output format"):
        F.make("nope", Path("."), None)
    # `import sphfluid` (and the registry) must not pull in the heavy writer packages
    code = ("import sys, sphfluid, sphfluid.io.formats as F; F.names(); "
            "heavy = [m for m in ('h5py', 'meshio', 'plyfile', 'imageio', 'moderngl', 'pysplashsurf', 'dask', "
            "'pandas', 'matplotlib') if m in sys.modules]; print(heavy); sys.exit(1 if heavy else 0)")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stdout + res.stderr


def test_scene_output_formats_accept_every_registered_name():
    from sphfluid.scenes.scene import output_formats

    assert set(F.names()) <= set(output_formats())


def test_missing_package_is_a_clear_error(monkeypatch, tmp_path):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "h5py" else real(name, *a))
    assert not F.available("hdf5")
    with pytest.raises(F.FormatUnavailable, match="h5py") as exc:
        F.make("hdf5", tmp_path, make_sim(2))
    assert isinstance(exc.value, F.OutputError) and exc.value.format == "hdf5"


# --- VTK -------------------------------------------------------------------------------------

_VTK_TYPES = {"Int8": "<i1", "UInt8": "<u1", "Int16": "<i2", "UInt16": "<u2", "Int32": "<i4", "UInt32": "<u4",
              "Int64": "<i8", "UInt64": "<u8", "Float32": "<f4", "Float64": "<f8"}


def _decode_data_array(el, compressed: bool, header: str) -> np.ndarray:
    """One <DataArray> of a VTK XML file, decoded with the standard library and NumPy only.

    VTK's file-format documentation: format="ascii" is whitespace-separated numbers;
    format="binary" is base64 of a header (integers of header_type) followed by the data.
    Uncompressed, the header is the data's byte count, encoded together with the data;
    with vtkZLibDataCompressor (meshio's default) it is [number of blocks, block size,
    last block's size, each block's compressed size], base64-encoded on its own, followed
    by the base64 of the zlib-compressed blocks.
    """
    import base64
    import zlib

    dtype = np.dtype(_VTK_TYPES[el.get("type")])
    ncomp = int(el.get("NumberOfComponents", "1"))
    text = "".join((el.text or "").split())
    fmt = el.get("format")
    if fmt == "ascii":
        flat = np.array((el.text or "").split(), dtype=dtype)
    elif fmt == "binary":
        hdt = np.dtype("<u8" if header == "UInt64" else "<u4")
        if compressed:
            first = base64.b64decode(text[:(hdt.itemsize * 4 + 2) // 3 * 4])  # holds the block count
            nblocks = int(np.frombuffer(first[:hdt.itemsize], hdt)[0])
            hlen = -(-(3 + nblocks) * hdt.itemsize // 3) * 4  # base64 characters of the header
            head = np.frombuffer(base64.b64decode(text[:hlen]), hdt)[:3 + nblocks]
            raw = base64.b64decode(text[hlen:])
            parts, at = [], 0
            for size in head[3:]:
                parts.append(zlib.decompress(raw[at:at + int(size)]))
                at += int(size)
            data = b"".join(parts)
            assert len(data) == (nblocks - 1) * int(head[1]) + int(head[2] or head[1]) if nblocks else len(data) == 0
        else:
            raw = base64.b64decode(text)
            nbytes = int(np.frombuffer(raw[:hdt.itemsize], hdt)[0])
            data = raw[hdt.itemsize:hdt.itemsize + nbytes]
        flat = np.frombuffer(data, dtype)
    else:
        raise AssertionError(f"DataArray format {fmt!r} is not one this reader knows")
    return flat.reshape(-1, ncomp) if ncomp > 1 else flat


def _read_vtu(path: Path):
    """(points (n, 3), connectivity, offsets, cell types, {name: array}) of a .vtu, parsed with
    xml.etree and decoded here: independent of meshio, which wrote it."""
    root = ET.parse(path).getroot()
    assert root.get("type") == "UnstructuredGrid" and root.get("byte_order") == "LittleEndian"
    compressed = root.get("compressor") is not None
    if compressed:
        assert root.get("compressor") == "vtkZLibDataCompressor"
    header = root.get("header_type", "UInt32")
    pieces = root.findall("./UnstructuredGrid/Piece")
    assert len(pieces) == 1
    piece = pieces[0]

    def arrays(section):
        return {el.get("Name"): _decode_data_array(el, compressed, header) for el in piece.find(section)}

    pts = arrays("Points")
    assert len(pts) == 1
    pts = next(iter(pts.values()))
    cells = arrays("Cells")
    data = arrays("PointData")
    assert pts.shape[0] == int(piece.get("NumberOfPoints"))
    assert cells["types"].shape[0] == int(piece.get("NumberOfCells"))
    return pts, cells["connectivity"], cells["offsets"], cells["types"], data


def _read_pvd(path: Path) -> list[tuple[float, str]]:
    """(time, file) of each DataSet of a ParaView collection, parsed with xml.etree."""
    root = ET.parse(path).getroot()
    assert root.get("type") == "Collection"
    return [(float(d.get("timestep")), d.get("file")) for d in root.iter("DataSet")]


def test_vtk_series(written):
    _needs("vtk")
    vdir = written["dir"] / "vtk"
    sets = _read_pvd(vdir / "particles.pvd")
    assert len(sets) == N_FRAMES
    times = [t for t, _ in sets]
    assert times == [f["time"] for f in written["frames"]]  # repr() of a float reads back exactly
    assert times == sorted(times) and times[-1] > 0
    assert [name for _, name in sets] == [f"frame_{f['index']:05d}.vtu" for f in written["frames"]]
    dim = written["dim"]
    for (_, name), rec in zip(sets, written["frames"]):
        pts, conn, offsets, types, data = _read_vtu(vdir / name)
        n = rec["x"].shape[0]
        assert pts.shape == (n, 3) and pts.dtype == np.float64
        np.testing.assert_array_equal(types, 1)  # VTK_VERTEX
        np.testing.assert_array_equal(conn, np.arange(n))  # one vertex cell per particle, in order
        np.testing.assert_array_equal(offsets, np.arange(1, n + 1))
        # float64 written as binary: the bits come back
        np.testing.assert_array_equal(pts[:, :dim], rec["x"])
        if dim == 2:
            assert np.all(pts[:, 2] == 0)
        for field in ("v", "a", "rho", "p", "mass", "id", "alpha", "normal", "speed"):
            assert field in data, f"{field} missing from point data"
        assert data["v"].shape == (n, 3)
        np.testing.assert_array_equal(data["v"][:, :dim], rec["v"])
        np.testing.assert_array_equal(data["a"][:, :dim], rec["a"])
        if dim == 2:
            assert np.all(data["v"][:, 2] == 0) and np.all(data["normal"][:, 2] == 0)
        for field in ("rho", "p", "mass"):
            np.testing.assert_array_equal(data[field], rec[field])
        np.testing.assert_array_equal(data["id"], np.arange(n))  # particle-id order
        np.testing.assert_array_equal(data["alpha"], 0.5 * np.arange(n))
        np.testing.assert_array_equal(data["normal"][:, :dim], rec["normal"])
        np.testing.assert_allclose(data["speed"], np.linalg.norm(rec["v"], axis=1), rtol=1e-15)


def test_vtu_reader_decodes_each_data_array_format(tmp_path):
    """The reader above against hand-made files in the three encodings (not written by meshio)."""
    import base64
    import zlib

    vals = np.array([1.5, -2.25, 3e-300, 7.0])
    raw = vals.astype("<f8").tobytes()
    hdr = np.array([len(raw)], "<u4").tobytes()
    comp = zlib.compress(raw)
    zhead = np.array([1, len(raw), len(raw), len(comp)], "<u4").tobytes()
    bodies = {
        "ascii": ("", "format=\"ascii\"", " ".join(repr(float(v)) for v in vals)),
        "binary": ("", "format=\"binary\"", base64.b64encode(hdr + raw).decode()),
        "zlib": (" compressor=\"vtkZLibDataCompressor\"", "format=\"binary\"",
                 base64.b64encode(zhead).decode() + base64.b64encode(comp).decode()),
    }
    for kind, (compressor, fmt, body) in bodies.items():
        root = ET.fromstring(f'<VTKFile type="UnstructuredGrid" byte_order="LittleEndian"{compressor}>'
                             f'<DataArray type="Float64" Name="rho" {fmt}>{body}</DataArray></VTKFile>')
        got = _decode_data_array(root.find("DataArray"), bool(compressor), "UInt32")
        np.testing.assert_array_equal(got, vals, err_msg=kind)


def test_vtk_resume_keeps_earlier_frames_and_drops_rewritten_ones(tmp_path):
    _needs("vtk")
    sim = make_sim(2)
    write_frames(sim, ["vtk"], tmp_path, n_frames=4, close=False)  # killed: no close
    # resumed from frame 2: frames 0, 1 stay, 2 and on are rewritten, 3 is gone
    write_frames(sim, ["vtk"], tmp_path, n_frames=1, first=2)
    entries = _read_pvd(tmp_path / "vtk" / "particles.pvd")
    assert [e[1] for e in entries] == ["frame_00000.vtu", "frame_00001.vtu", "frame_00002.vtu"]
    assert entries[2][0] == pytest.approx(sim.state.time - STEPS_BETWEEN * sim.params.time_step)


# --- PLY -------------------------------------------------------------------------------------

def test_ply_frames(written):
    _needs("ply")
    from plyfile import PlyData

    dim = written["dim"]
    for rec in written["frames"]:
        ply = PlyData.read(str(written["dir"] / "ply" / f"frame_{rec['index']:05d}.ply"))
        assert not ply.text and ply.byte_order == "<"
        v = ply["vertex"].data
        n = rec["x"].shape[0]
        assert len(v) == n
        names = v.dtype.names
        for name in ("x", "y", "z", "vx", "vy", "vz", "rho", "p", "mass", "id", "alpha", "speed", "red", "green",
                     "blue"):
            assert name in names, name
        assert [f"normal{c}" for c in "xyz"[:dim]] == [c for c in names if c.startswith("normal")][:dim]
        np.testing.assert_allclose(np.column_stack([v[c] for c in "xyz"[:dim]]), rec["x"], rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(v["vx"], rec["v"][:, 0], rtol=1e-5, atol=1e-5)
        np.testing.assert_allclose(v["rho"], rec["rho"], rtol=1e-6)
        np.testing.assert_array_equal(v["id"], np.arange(n))
        np.testing.assert_allclose(v["alpha"], 0.5 * np.arange(n))
        assert v["red"].dtype == np.uint8
        assert {ln for ln in ply.comments if ln.startswith("time ")} == {f"time {rec['time']!r}"}


# --- HDF5 ------------------------------------------------------------------------------------

def test_hdf5_file(written):
    _needs("hdf5")
    import h5py

    sim, dim = written["sim"], written["dim"]
    path = written["dir"] / "particles.h5"
    assert path.exists() and not (written["dir"] / ".particles.h5.partial").exists()
    with h5py.File(path, "r") as f:
        assert f.attrs["format"] == "sphfluid-particles" and f.attrs["dim"] == dim
        n = int(f.attrs["n_particles"])
        np.testing.assert_allclose(f["time"][:], [r["time"] for r in written["frames"]])
        np.testing.assert_array_equal(f["frame"][:], np.arange(N_FRAMES))
        assert f["fields/x"].shape == (N_FRAMES, n, dim)
        assert f["fields/rho"].shape == (N_FRAMES, n)
        assert f["fields/x"].attrs["unit"] == "m"
        for k, rec in enumerate(written["frames"]):
            for name in ("x", "v", "rho", "p", "id", "alpha", "normal"):
                np.testing.assert_array_equal(f["fields"][name][k], rec[name])
        # the resolved scene: TOML text that loads back, with the live-changed parameter
        text = f.attrs["scene"]
        assert tomllib.loads(text)["parameters"]["viscosity"] == 7.5
        back = sphfluid.scenes.loads(text)
        assert back.dim == dim and back.parameters["viscosity"] == 7.5
        assert f["parameters"].attrs["viscosity"] == 7.5
        assert list(f["parameters"].attrs["gravity"]) == list(sim.params.gravity)


def test_hdf5_field_added_mid_run(tmp_path):
    _needs("hdf5")
    import h5py

    sim = make_sim(2)
    w = F.make("hdf5", tmp_path, sim)
    w.write(0, sim)
    sim.state.add_field("late")[:] = 2.0  # a solver that creates a field after the first frame
    w.write(1, sim)
    w.close(sim)
    with h5py.File(tmp_path / "particles.h5", "r") as f:
        late = f["fields/late"][:]
        assert late.shape == (2, sim.state.n)
        assert np.all(np.isnan(late[0])) and np.all(late[1] == 2.0)
        assert "late" in list(f.attrs["fields"])


def test_hdf5_resume_after_a_crash(tmp_path):
    _needs("hdf5")
    import h5py

    sim = make_sim(2)
    _, writers = write_frames(sim, ["hdf5"], tmp_path, n_frames=3, close=False)
    writers["hdf5"].file.close()  # the process died: the file was flushed but never committed
    assert not (tmp_path / "particles.h5").exists()
    with h5py.File(tmp_path / ".particles.h5.partial", "r") as f:
        assert f["time"].shape == (3,)  # every flushed frame survived
    rec, _ = write_frames(sim, ["hdf5"], tmp_path, n_frames=2, first=1)  # resumed from frame 1
    with h5py.File(tmp_path / "particles.h5", "r") as f:
        np.testing.assert_array_equal(f["frame"][:], [0, 1, 2])
        np.testing.assert_array_equal(f["fields/x"][1], rec[0]["x"])
        np.testing.assert_array_equal(f["fields/x"][2], rec[1]["x"])


# --- videos ----------------------------------------------------------------------------------

@pytest.mark.parametrize("fmt", ["mp4", "gif"])
@pytest.mark.parametrize("dim", [2, 3], ids=["2d", "3d"])
def test_video(fmt, dim, tmp_path):
    _needs(fmt)
    import imageio.v3 as iio

    sim = make_sim(dim)
    write_frames(sim, [fmt], tmp_path, n_frames=4)
    path = tmp_path / f"movie.{fmt}"
    assert path.exists() and not (tmp_path / f".movie-{fmt}").exists()
    frames = iio.imread(path, index=None)
    assert frames.shape[0] == 4
    bg = (render.BACKGROUND * 255).astype(int)
    for img in frames:
        rgb = img[..., :3].astype(int)
        assert rgb.std() > 5, "blank frame"
        # particle pixels: coloured (far from the grey background and the domain fill)
        coloured = np.abs(rgb - bg).sum(axis=-1) > 60
        assert coloured.mean() > 0.005
    # the fluid moves between the first and last frame
    assert np.abs(frames[0].astype(int) - frames[-1].astype(int)).mean() > 1.0


def test_video_plays_in_real_time(tmp_path):
    _needs("mp4")
    import imageio.v3 as iio

    from sphfluid.io.video import GifWriter, Mp4Writer

    sim = make_sim(2, "muller2003")  # its fixed step puts the frames exactly 1/25 s apart
    w = Mp4Writer(tmp_path, sim)
    assert w.fps == sim.scene.frame_rate  # nothing written yet: the scene's rate
    w.times = [0.0, 0.04, 0.08, 0.12]
    assert w.fps == pytest.approx(25.0)
    w.times = [0.0, 0.001, 0.002]  # a frame every millisecond: as fast as players go
    assert w.fps == 60.0 and GifWriter(tmp_path, sim).max_fps == 50.0
    # frames 1/25 s apart in simulated time: a 25 fps video
    sim.params.set("time_step", 0.001)
    writer = F.make("mp4", tmp_path / "rt", sim)
    for i in range(3):
        writer.write(i, sim)
        sim.run(steps=40)
    writer.close(sim)
    assert iio.immeta(tmp_path / "rt" / "movie.mp4")["fps"] == pytest.approx(25.0)


def test_render_orientation_and_backends_agree():
    """A particle in the upper left of a 2D domain is drawn in the upper left of the picture."""
    sim = make_sim(2)
    lo, hi = np.array(sim.scene.domain_lower), np.array(sim.scene.domain_upper)
    x = np.array([[lo[0] + 0.1 * (hi - lo)[0], lo[1] + 0.9 * (hi - lo)[1]]])
    size = render.image_size(2, lo, hi, 320)
    r = render.Renderer(2, lo, hi, size, radius=0.03, geometry=sim.geometry, backend="numpy")
    img = r.render(x, np.array([1.0])).astype(int)
    h, w = img.shape[:2]
    yellow = np.abs(img - (render.COLORMAP[-1] * 255).astype(int)).sum(axis=-1) < 30
    rows, cols = np.nonzero(yellow)
    assert rows.size > 10
    assert rows.mean() < 0.3 * h and cols.mean() < 0.3 * w
    if render.gl_context() is None:
        pytest.skip(f"no OpenGL here: {render.gl_error()}")
    for dim in (2, 3):
        s = make_sim(dim)
        a = render.render_sim(s, width=320, backend="numpy").astype(float)
        b = render.render_sim(s, width=320, backend="gl").astype(float)
        assert np.abs(a - b).mean() < 6.0, f"{dim}D: the GL and NumPy pictures differ"


# --- surface meshes --------------------------------------------------------------------------

def test_surface_mesh_3d(tmp_path):
    _needs("surface")
    from plyfile import PlyData

    sim = make_sim(3)
    write_frames(sim, ["surface"], tmp_path, n_frames=1)
    ply = PlyData.read(str(tmp_path / "surface" / "frame_00000.ply"))
    verts = np.column_stack([ply["vertex"].data[c] for c in "xyz"])
    faces = np.vstack(ply["face"].data["vertex_indices"])
    assert len(faces) > 100 and faces.max() < len(verts)
    # the block [0, 0.4] x [0, 0.8] x [0, 0.6] (spacing 0.06): the surface hugs it
    lo, hi = verts.min(axis=0), verts.max(axis=0)
    assert np.all(lo > -0.1) and np.all(lo < 0.1)
    np.testing.assert_allclose(hi, [0.4, 0.8, 0.6], atol=0.1)
    # a closed surface: every edge is shared by exactly two triangles
    edges = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    assert np.mean(counts == 2) > 0.99


def test_surface_refuses_2d(tmp_path):
    _needs("surface")
    with pytest.raises(F.FormatUnavailable, match="3D"):
        F.make("surface", tmp_path, make_sim(2))


# --- failures: unwritable folders, full disks ------------------------------------------------

@pytest.mark.parametrize("fmt", ["npz", "vtk", "ply", "hdf5", "mp4", "gif"])
def test_unwritable_folder_is_an_output_error(fmt, tmp_path):
    _needs(fmt)
    blocker = tmp_path / "file.txt"
    blocker.write_text("a file where the run folder should go")
    sim = make_sim(2)
    with pytest.raises(F.OutputError) as exc:
        w = F.make(fmt, blocker / "out", sim)
        w.write(0, sim)
        w.close(sim)
    assert "Not a directory" in exc.value.reason
    assert str(blocker) in str(exc.value)


@pytest.mark.parametrize("fmt,target", [("npz", "numpy.savez"), ("vtk", "sphfluid.io.vtk.meshio.write"),
                                        ("ply", "plyfile.PlyData.write")])
def test_full_disk_keeps_earlier_frames(fmt, target, tmp_path, monkeypatch):
    _needs(fmt)
    sim = make_sim(2)
    w = F.make(fmt, tmp_path, sim)
    for i in range(2):
        w.write(i, sim)
        sim.run(steps=5)

    def full(*args, **kwargs):
        dest = args[1] if fmt == "ply" else args[0]
        # the library got this far, then the disk was full
        if hasattr(dest, "write"):
            dest.write(b"half a frame")
        else:
            Path(str(dest)).write_bytes(b"half a frame")
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(target, full)
    with pytest.raises(F.OutputError) as exc:
        w.write(2, sim)
    assert "ENOSPC" in exc.value.reason
    monkeypatch.undo()
    sub = {"npz": "frames", "vtk": "vtk", "ply": "ply"}[fmt]
    files = sorted(p.name for p in (tmp_path / sub).iterdir())
    ext = {"npz": "npz", "vtk": "vtu", "ply": "ply"}[fmt]
    assert [f for f in files if f.startswith("frame_")] == [f"frame_0000{i}.{ext}" for i in range(2)]
    assert not [f for f in files if ".tmp-" in f], "the half-written temporary was left behind"
    if fmt == "npz":
        with np.load(tmp_path / "frames" / "frame_00001.npz") as z:
            assert z["x"].shape == sim.state.x.shape
    if fmt == "vtk":
        assert [e[1] for e in _read_pvd(tmp_path / "vtk" / "particles.pvd")] == ["frame_00000.vtu", "frame_00001.vtu"]


# --- probes.csv, gauges.csv and their HDF5 groups (io/sensors.py) -------------------------------------

SENSOR_SCENE = """\
dimension = 2
solver = "dfsph"
end_time = 1.0
[domain]
lower = [0.0, 0.0]
upper = [0.2, 0.4]
[[fluid]]
shape = "box"
lower = [0.0, 0.0]
upper = [0.2, 0.12]
[parameters]
particle_spacing = 0.02
[[probe]]
name = "wall p1"
point = [0.0, 0.03]
quantity = ["pressure", "velocity"]
[[probe]]
name = "air"
point = [0.1, 0.35]
quantity = "speed"
[[probe]]
name = "fast"
point = [0.1, 0.05]
quantity = "density"
rate = 250.0
[[gauge]]
name = "h1"
start = [0.1, 0.0]
end = [0.1, 0.4]
every = 2
"""


def _sensor_sim():
    from sphfluid.scenes import loads  # noqa: PLC0415

    return sphfluid.Simulation(loads(SENSOR_SCENE, source="sensors.toml"))


def _csv(path: Path) -> tuple[list[str], list[list[str]]]:
    import csv  # noqa: PLC0415

    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    return rows[0], rows[1:]


def test_probe_and_gauge_series_in_the_run_folder(tmp_path):
    _needs("hdf5")
    import h5py  # noqa: PLC0415

    from sphfluid.io.run import run_headless  # noqa: PLC0415

    sim = _sensor_sim()
    res = run_headless(sim, tmp_path / "run", steps=30, formats=["npz", "hdf5"])
    assert res.status == "completed"
    header, rows = _csv(tmp_path / "run" / "probes.csv")
    assert header == ["time_s", "step", "wall_p1_pressure_Pa", "wall_p1_velocity_x_m/s", "wall_p1_velocity_y_m/s",
                      "air_speed_m/s", "fast_density_kg/m^3"]
    assert [int(r[1]) for r in rows] == list(range(31))  # every step by default, step 0 included
    assert all(r[5] == "nan" for r in rows)  # a point in the air: NaN, not 0
    # the last row is what the API reads off the final state
    last = [float(c) for c in rows[-1][2:5]]
    np.testing.assert_allclose(last[0], sim.probe([[0.0, 0.03]], "pressure")[0], rtol=1e-15)
    np.testing.assert_allclose(last[1:], sim.probe([[0.0, 0.03]], "velocity")[0], rtol=1e-15)
    # rate = 250 Hz: the first step at or past each multiple of 4 ms, and only those
    times = np.array([float(r[0]) for r in rows])
    sampled = [r[6] != "" for r in rows]
    expected = [k == 0 or np.floor(times[k] * 250 + 1e-9) > np.floor(times[k - 1] * 250 + 1e-9)
                for k in range(len(rows))]
    assert sampled == expected and 1 < sum(sampled) < len(rows)
    for r, s in zip(rows, sampled):
        if s:
            assert 900.0 < float(r[6]) < 1100.0
    from sphfluid.io.sensors import read_series  # noqa: PLC0415

    h2, arr = read_series(tmp_path / "run" / "probes.csv")  # the helper: empty cells and nan both NaN
    assert h2 == header and arr.shape == (31, 7)
    assert np.isnan(arr[:, 5]).all() and np.isnan(arr[:, 6]).sum() == len(rows) - sum(sampled)
    gheader, grows = _csv(tmp_path / "run" / "gauges.csv")
    assert gheader == ["time_s", "step", "h1_level_m"]
    assert [int(r[1]) for r in grows] == list(range(0, 31, 2))
    for r in grows:  # a still tank: the fill height within the lattice spacing
        assert abs(float(r[2]) - 0.12) < 0.02
    with h5py.File(tmp_path / "run" / "particles.h5") as f:
        p = f["probes/wall_p1"]
        assert p["pressure"].attrs["unit"] == "Pa" and p["velocity"].attrs["unit"] == "m/s"
        assert p["velocity"].shape == (31, 2) and p["time"].attrs["unit"] == "s"
        np.testing.assert_array_equal(p["pressure"][:], [float(r[2]) for r in rows])
        np.testing.assert_array_equal(p["step"][:], np.arange(31))
        np.testing.assert_array_equal(p.attrs["point"], [0.0, 0.03])
        fast = f["probes/fast"]
        assert fast["density"].attrs["unit"] == "kg/m^3" and fast.attrs["rate_Hz"] == 250.0
        assert fast["density"].shape == (sum(sampled),)
        assert np.all(np.isnan(f["probes/air/speed"][:]))
        g = f["gauges/h1"]
        assert g["level"].attrs["unit"] == "m"
        np.testing.assert_array_equal(g["level"][:], [float(r[2]) for r in grows])
        np.testing.assert_array_equal(g.attrs["start"], [0.1, 0.0])


def test_resume_continues_the_series_without_duplicates_or_gaps(tmp_path):
    """A run stopped without a new checkpoint (the rows after its last checkpoint are on disk, the
    last one torn by the kill) and resumed writes the uninterrupted run's series, byte for byte."""
    _needs("hdf5")
    import h5py  # noqa: PLC0415

    from sphfluid.io.run import resume_headless, run_headless  # noqa: PLC0415

    ref = run_headless(_sensor_sim(), tmp_path / "ref", steps=40, formats=["hdf5"], checkpoint_every=10)
    assert ref.status == "completed"

    class StopAt25:
        def update(self, sim):
            if sim.step_count == 25:
                raise KeyboardInterrupt  # a second Ctrl-C: no checkpoint of this state

        def close(self):
            pass

    run = tmp_path / "run"
    first = run_headless(_sensor_sim(), run, steps=40, formats=["hdf5"], checkpoint_every=10, progress=StopAt25())
    assert first.status == "interrupted"
    _, rows = _csv(run / "probes.csv")
    assert int(rows[-1][1]) == 25  # rows past the checkpoint (step 20) are on disk
    with open(run / "gauges.csv", "a") as fh:
        fh.write("0.0421,2")  # a row torn by a kill
    again = resume_headless(run)
    assert again.status == "completed"
    for name in ("probes.csv", "gauges.csv"):
        assert (run / name).read_bytes() == (tmp_path / "ref" / name).read_bytes(), name
    _, rows = _csv(run / "probes.csv")
    assert [int(r[1]) for r in rows] == list(range(41))
    with h5py.File(run / "particles.h5") as f, h5py.File(tmp_path / "ref" / "particles.h5") as g:
        for key in ("probes/wall_p1/pressure", "probes/fast/step", "gauges/h1/level"):
            np.testing.assert_array_equal(f[key][:], g[key][:])
