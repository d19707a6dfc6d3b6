"""Pure maths of the viewer: cameras (picking), colour maps, wall geometry."""

from __future__ import annotations

import numpy as np
import pytest

from sphfluid import colormaps
from sphfluid.viewer.camera import Camera2D, Camera3D


def test_camera2d_round_trip_fit_pan_zoom():
    cam = Camera2D(800, 600)
    cam.fit([0, 0], [1.6, 1.0])
    corners = cam.world_to_screen(np.array([[0, 0], [1.6, 1.0]]))
    assert (corners >= 0).all() and (corners[:, 0] <= 800).all() and (corners[:, 1] <= 600).all()
    p = np.array([0.3, 0.7])
    np.testing.assert_allclose(cam.screen_to_world(cam.world_to_screen(p)), p)
    px = cam.world_to_screen(p)
    cam.zoom(2.0, about=px)
    np.testing.assert_allclose(cam.world_to_screen(p), px)  # zoom about the cursor keeps it put
    cam.pan(10, -5)
    np.testing.assert_allclose(cam.world_to_screen(p), px + [10, -5])
    clip = cam.matrix() @ np.array([*cam.center, 0, 1])
    np.testing.assert_allclose(clip[:2], 0, atol=1e-12)


def test_camera3d_projects_and_picks_on_the_plane_facing_the_camera():
    cam = Camera3D(800, 600)
    cam.fit([0, 0, 0], [1.6, 1.0, 0.6])
    centre = np.array([0.8, 0.5, 0.3])
    np.testing.assert_allclose(cam.world_to_screen(centre), [400, 300], atol=1e-9)
    p = np.array([0.5, 0.6, 0.25])
    hit = cam.pick(cam.world_to_screen(p), through=p)
    np.testing.assert_allclose(hit, p, atol=1e-9)
    # the picked point lies on the plane through `through` with the camera's forward normal
    q = cam.pick([100, 120], through=centre)
    assert abs((q - centre) @ cam.forward()) < 1e-9
    corners = np.array([[x, y, z] for x in (0, 1.6) for y in (0, 1) for z in (0, 0.6)])
    s = cam.world_to_screen(corners)
    assert (s >= 0).all() and (s[:, 0] <= 800).all() and (s[:, 1] <= 600).all()
    d0 = cam.distance
    cam.zoom(2.0)
    assert cam.distance == pytest.approx(d0 / 2)
    cam.orbit(100, 0)
    np.testing.assert_allclose(cam.world_to_screen(cam.target), [400, 300], atol=1e-9)


@pytest.mark.parametrize("name", colormaps.names())
def test_colormaps_are_tables_in_unit_range(name):
    lut = colormaps.lut(name)
    assert lut.shape == (colormaps.LUT_SIZE, 3) and lut.dtype == np.float32
    assert lut.min() >= 0 and lut.max() <= 1
    assert np.abs(np.diff(lut, axis=0)).max() < 0.1  # smooth
    np.testing.assert_allclose(colormaps.sample(name, [0.0, 1.0]), lut[[0, -1]])


def test_auto_range_widens_at_once_and_narrows_slowly():
    r = colormaps.AutoRange(relax=0.1)
    assert r.update(np.array([0.0, 2.0], np.float32), "density") == (0.0, 2.0)
    assert r.update(np.array([-1.0, 1.0], np.float32), "density")[0] == -1.0
    lo, hi = r.update(np.array([0.0, 1.0], np.float32), "density")
    assert -1.0 < lo < 0.0 and 1.0 < hi < 2.0
    assert r.update(np.array([3.0, 4.0], np.float32), "speed")[0] == pytest.approx(lo + 0.1 * (0 - lo))


def test_wall_geometry_of_every_builtin_scene():
    pytest.importorskip("moderngl")
    from sphfluid import scenes
    from sphfluid.viewer.renderer import wall_geometry

    for name in scenes.names():
        for dim in (2, 3):
            g = scenes.load(name, dim).geometry()
            lines, tris, edges = wall_geometry(g)
            assert lines.shape == ((8 if dim == 2 else 24), 3)
            assert tris.shape[0] % 3 == 0 and edges.shape[0] % 2 == 0
            for arr in (tris, edges):
                if arr.size:  # obstacles stay inside the tank
                    assert (arr[:, :dim] >= g.lower - 1e-9).all() and (arr[:, :dim] <= g.upper + 1e-9).all()
            if g.n_polytopes:
                assert edges.size > 0
