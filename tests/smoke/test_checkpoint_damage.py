"""Every unreadable checkpoint: `sphfluid resume` exits 2 with one line saying what is wrong."""

from __future__ import annotations

import json
import shutil
import zipfile

import numpy as np
import pytest

from sphfluid.cli import main

SCENE = """
dimension = 2
solver = "muller2003"
end_time = 0.01
[domain]
lower = [0.0, 0.0]
upper = [0.3, 0.3]
[[fluid]]
shape = "box"
lower = [0.0, 0.0]
upper = [0.1, 0.1]
[parameters]
particle_spacing = 0.02
"""


@pytest.fixture(scope="module")
def good_run(tmp_path_factory):
    base = tmp_path_factory.mktemp("ck")
    (base / "s.toml").write_text(SCENE)
    run = base / "run"
    assert main(["run", str(base / "s.toml"), "--steps", "3", "--out", str(run), "--quiet"]) == 0
    return run


def _copy(good_run, tmp_path):
    dst = tmp_path / "run"
    shutil.copytree(good_run, dst)
    return dst, dst / "checkpoint.npz"


def _rewrite(path, change):
    """Rewrite the npz with ``change(entries)`` applied (entries: name -> array)."""
    with np.load(path, allow_pickle=False) as z:
        entries = {k: z[k] for k in z.files}
    change(entries)
    np.savez(path, **entries)


def _meta(entries, **updates):
    meta = json.loads(str(entries["meta"][()]))
    meta.update(updates)
    for k, v in list(meta.items()):
        if v is _DROP:
            del meta[k]
    entries["meta"] = np.array(json.dumps(meta))


_DROP = object()


def _resume(capsys, run):
    rc = main(["resume", str(run), "--quiet"])
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert "Traceback" not in err
    assert len(lines) == 1 and lines[0].startswith("sphfluid: error: "), err
    return rc, lines[0]


def test_truncated(good_run, tmp_path, capsys):
    run, ck = _copy(good_run, tmp_path)
    ck.write_bytes(ck.read_bytes()[:1000])
    rc, line = _resume(capsys, run)
    assert rc == 2 and "truncated or damaged" in line and "1000 bytes" in line


def test_random_bytes_do_not_talk_about_pickles(good_run, tmp_path, capsys):
    run, ck = _copy(good_run, tmp_path)
    ck.write_bytes(np.random.default_rng(1).integers(0, 256, 4096, dtype=np.uint8).tobytes())
    rc, line = _resume(capsys, run)
    assert rc == 2 and "not a sphfluid checkpoint" in line and "pickle" not in line


def test_empty_file(good_run, tmp_path, capsys):
    run, ck = _copy(good_run, tmp_path)
    ck.write_bytes(b"")
    rc, line = _resume(capsys, run)
    assert rc == 2 and "empty file" in line


def test_a_damaged_entry(good_run, tmp_path, capsys):
    run, ck = _copy(good_run, tmp_path)
    data = bytearray(ck.read_bytes())
    with zipfile.ZipFile(ck) as z:
        info = z.getinfo("fields/x.npy")
    # flip bytes inside the stored x array: the zip's CRC check catches it
    start = info.header_offset + 30 + len(info.filename) + len(info.extra) + 200
    data[start:start + 16] = bytes(16)
    ck.write_bytes(bytes(data))
    rc, line = _resume(capsys, run)
    assert rc == 2 and "'fields/x' is damaged" in line


def test_a_newer_version(good_run, tmp_path, capsys):
    run, ck = _copy(good_run, tmp_path)
    _rewrite(ck, lambda e: _meta(e, version=99))
    rc, line = _resume(capsys, run)
    assert rc == 2 and "version 99 is newer" in line


@pytest.mark.parametrize("version", [0, "1", None])
def test_a_version_that_is_not_one(good_run, tmp_path, capsys, version):
    run, ck = _copy(good_run, tmp_path)
    _rewrite(ck, lambda e: _meta(e, version=version))
    rc, line = _resume(capsys, run)
    assert rc == 2 and "version" in line


def test_another_format(good_run, tmp_path, capsys):
    run, ck = _copy(good_run, tmp_path)
    _rewrite(ck, lambda e: _meta(e, format="something-else"))
    rc, line = _resume(capsys, run)
    assert rc == 2 and "not a sphfluid checkpoint (format 'something-else')" in line


@pytest.mark.parametrize("entry", ["meta", "fields/x", "time", "scene"])
def test_a_missing_entry(good_run, tmp_path, capsys, entry):
    run, ck = _copy(good_run, tmp_path)
    _rewrite(ck, lambda e: e.pop(entry))
    rc, line = _resume(capsys, run)
    assert rc == 2 and f"missing entry '{entry}'" in line


@pytest.mark.parametrize("key", ["particles", "built_rest_density", "parameters", "fields"])
def test_a_record_without_a_key(good_run, tmp_path, capsys, key):
    run, ck = _copy(good_run, tmp_path)
    _rewrite(ck, lambda e: _meta(e, **{key: _DROP}))
    rc, line = _resume(capsys, run)
    assert rc == 2 and key in line


def test_a_missing_core_field(good_run, tmp_path, capsys):
    run, ck = _copy(good_run, tmp_path)

    def drop_rho(e):
        meta = json.loads(str(e["meta"][()]))
        meta["fields"] = [f for f in meta["fields"] if f != "rho"]
        e["meta"] = np.array(json.dumps(meta))
        e.pop("fields/rho")
    _rewrite(ck, drop_rho)
    rc, line = _resume(capsys, run)
    assert rc == 2 and "missing fields rho" in line


def test_positions_of_the_wrong_shape(good_run, tmp_path, capsys):
    run, ck = _copy(good_run, tmp_path)

    def flatten(e):
        e["fields/x"] = e["fields/x"][:, :1].copy()
    _rewrite(ck, flatten)
    rc, line = _resume(capsys, run)
    assert rc == 2 and "field 'x' has shape" in line


def test_the_untouched_checkpoint_still_resumes(good_run, tmp_path, capsys):
    run, _ = _copy(good_run, tmp_path)
    assert main(["resume", str(run), "--quiet"]) == 0
