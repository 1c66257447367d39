"""FisheyeLens and the cube-face tables against analytic formulas (no rendering)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rc_testbed.fisheye import FisheyeLens, cube


def _random_dirs(n: int, theta_max: float, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    theta = rng.uniform(0.0, theta_max, n)
    phi = rng.uniform(-math.pi, math.pi, n)
    return np.stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), -np.cos(theta)], axis=1)


def test_focal_length_matches_the_notes():
    assert FisheyeLens().f == pytest.approx(80.0 / math.radians(92.5))
    assert FisheyeLens().f == pytest.approx(49.553, abs=1e-3)
    assert FisheyeLens(model="equisolid").f == pytest.approx(55.374, abs=1e-3)
    lens = FisheyeLens(size=160)
    assert (lens.cx, lens.cy) == (80.0, 80.0)


@pytest.mark.parametrize("model", ["equidistant", "equisolid"])
def test_project_matches_the_analytic_formula(model):
    lens = FisheyeLens(model=model)
    dirs = _random_dirs(2000, lens.theta_max_rad)
    uv = lens.project(dirs * 3.7)  # any length
    theta = np.arccos(-dirs[:, 2])
    r_expected = lens.f * theta if model == "equidistant" else 2 * lens.f * np.sin(theta / 2)
    du, dv = uv[:, 0] - lens.cx, uv[:, 1] - lens.cy
    np.testing.assert_allclose(np.hypot(du, dv), r_expected, atol=1e-9)
    # Azimuth: +x to the right (u grows), +y up (v shrinks).
    lateral = np.hypot(dirs[:, 0], dirs[:, 1])
    np.testing.assert_allclose(du, r_expected * dirs[:, 0] / lateral, atol=1e-9)
    np.testing.assert_allclose(dv, -r_expected * dirs[:, 1] / lateral, atol=1e-9)


@pytest.mark.parametrize("model", ["equidistant", "equisolid"])
def test_unproject_inverts_project(model):
    lens = FisheyeLens(model=model)
    dirs = _random_dirs(2000, lens.theta_max_rad, seed=1)
    np.testing.assert_allclose(lens.unproject(lens.project(dirs)), dirs, atol=1e-9)
    pix = np.random.default_rng(2).uniform(0, lens.size, (2000, 2))
    pix = pix[np.hypot(pix[:, 0] - lens.cx, pix[:, 1] - lens.cy) <= lens.radius_px]
    back = lens.unproject(pix)
    np.testing.assert_allclose(np.linalg.norm(back, axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(lens.project(back), pix, atol=1e-9)


def test_conventions_axis_edge_and_corners():
    lens = FisheyeLens()
    np.testing.assert_allclose(lens.project(np.array([[0, 0, -1.0]])), [[80, 80]])
    edge = math.radians(92.5)
    right = np.array([[math.sin(edge), 0, -math.cos(edge)]])
    np.testing.assert_allclose(lens.project(right), [[160, 80]], atol=1e-9)
    up = np.array([[0, math.sin(edge), -math.cos(edge)]])
    np.testing.assert_allclose(lens.project(up), [[80, 0]], atol=1e-9)
    mask = lens.inside_mask()
    assert mask[80, 80] and not mask[0, 0] and not mask[159, 159]
    assert 0.75 < mask.mean() < 0.8  # pi/4 of the square


def test_intrinsics_are_published_values():
    lens = FisheyeLens(size=128, fov_deg=170.0, model="equisolid")
    intr = lens.intrinsics()
    assert intr == {"model": "equisolid", "f": lens.f, "cx": 64.0, "cy": 64.0, "fov_deg": 170.0, "size": 128}


def test_invalid_configs_are_rejected():
    with pytest.raises(ValueError, match="model"):
        FisheyeLens(model="stereographic")
    with pytest.raises(ValueError):
        FisheyeLens(fov_deg=0)
    with pytest.raises(ValueError):
        cube.make_faces(FisheyeLens(fov_deg=300), 100)


@pytest.mark.parametrize("model", ["equidistant", "equisolid"])
def test_tables_sample_inside_the_faces_rendered_region(model):
    # Every in-circle pixel must read from its own face, at least half a pixel
    # inside its rendered border, so bilinear sampling never crosses faces.
    lens = FisheyeLens(model=model)
    faces = cube.make_faces(lens, cube.default_face_px(lens))
    assert [f.name for f in faces] == ["front", "right", "left", "up", "down"]
    side = [f for f in faces if f.name != "front"]
    # Side faces are trimmed to a little over their front half.
    assert all(min(f.width_px, f.height_px) < 0.6 * faces[0].width_px for f in side)
    vps, w, h = cube.layout(faces, 2)
    # The up and down faces share a column: the atlas is a tenth bigger than its faces (a
    # quarter with every face side by side), and no two viewports overlap.
    assert w * h <= 1.1 * 2 * sum(f.width_px * f.height_px for f in faces)
    covered = np.zeros((h, w), int)
    for vp in vps:
        covered[vp.y : vp.y + vp.face.height_px, vp.x : vp.x + vp.face.width_px] += 1
    assert covered.max() == 1
    mx, my = cube.lookup_tables(lens, vps, 2)
    inside = np.tile(lens.inside_mask(), (2, 1))
    assert mx.shape == (2 * lens.size, lens.size)
    assert (mx[~inside] < -100).all()
    x, y = mx[inside], my[inside]
    owner = np.zeros(x.shape, bool)
    for vp in vps:
        f = vp.face
        within = (x >= vp.x) & (x <= vp.x + f.width_px - 1) & (y >= vp.y) & (y <= vp.y + f.height_px - 1)
        owner |= within
    assert owner.all()
    assert x.max() <= w - 1 and y.max() <= h - 1


def test_tables_agree_with_face_projection():
    # A ray straight along each face axis lands at the centre of that face's full square.
    lens = FisheyeLens()
    faces = cube.make_faces(lens, 100)
    front = faces[0]
    assert front.width_px == front.height_px == 102
    assert front.a0 == pytest.approx(-1.02) and front.a1 == pytest.approx(1.02)
    vps, _, _ = cube.layout(faces, 1)
    mx, my = cube.lookup_tables(lens, vps, 1)
    # The centre pixel (80.5, 80.5) is ~0.01 rad off axis: centre of the front face +- 0.5 px.
    assert abs(mx[80, 80] - (51 - 0.5 + 0.5 * 50 / lens.f)) < 0.05
