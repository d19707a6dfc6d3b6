"""Headless code never needs the viewer: ``import sphfluid`` works without imgui-bundle."""

from __future__ import annotations

import subprocess
import sys

BLOCK = """
import sys, importlib.abc
class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path, target=None):
        if name.split('.')[0] in ('imgui_bundle', 'moderngl', 'imageio_ffmpeg', 'glcontext'):
            raise ImportError('blocked for the test: ' + name)
sys.meta_path.insert(0, Block())
"""


def _run(code: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", BLOCK + code], capture_output=True, text=True, timeout=120)


def test_import_sphfluid_without_window_libraries():
    proc = _run("""
import sphfluid
sim = sphfluid.Simulation.from_scene('dam-break', dim=2, particle_spacing=0.04)
sim.step()
assert not any(m.startswith('sphfluid.viewer') for m in sys.modules), 'headless code imported the viewer'
assert not any(m.startswith(('imgui_bundle', 'moderngl')) for m in sys.modules)
print('ok')
""")
    assert proc.returncode == 0 and "ok" in proc.stdout, proc.stderr


def test_viewer_package_imports_and_says_what_is_missing():
    proc = _run("""
import sphfluid.viewer as v
from sphfluid.viewer import controller, camera   # the headless parts work
assert not v.available()
try:
    v.run_viewer('dam-break')
except v.ViewerUnavailable as exc:
    print('unavailable:', exc)
sys.exit(v.main(['dam-break']))
""")
    assert proc.returncode == 2, proc.stderr
    assert "unavailable:" in proc.stdout and "sphfluid[viewer]" in proc.stdout
    assert "imgui_bundle" in proc.stderr
