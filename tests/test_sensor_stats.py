"""``python -m robotapp.tools.sensor_stats`` (robotapp/tools/sensor_stats.py): the depth
sensor figures of rendered frames, of frames written as 16-bit PNG, and (skipped when they
are absent: they are not part of the repository) of the real frames."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from robotapp.tools import sensor_stats as ss
from robotapp.world.sensor_structured_light import StructuredLightNoise
from tests.helpers import REALDATA

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def vga() -> tuple[list[np.ndarray], ss.Camera]:
    return ss.rendered_frames("kinect1_vga", 3, seed=1)


def test_rendered_structured_light_figures_show_the_model(
    vga: tuple[list[np.ndarray], ss.Camera],
) -> None:
    frames, cam = vga
    assert (cam.fx, frames[0].shape) == (525.0, (480, 640))
    figures = ss.summary(ss.measure(frames, cam))
    floor = figures["noise_mm"]["floor"]  # type: ignore[index]
    steps = {float(k.split("-")[0]) + 0.25: v[1] for k, v in floor.items()}
    coef = StructuredLightNoise().step_inv * 1e3
    for z, step in steps.items():
        if z > 2.0:  # (nearer bins hold too few distinct levels for the median gap)
            assert step == pytest.approx(coef * z * z, rel=0.2)
    assert len(steps) >= 4
    assert figures["shadow_left_of_near_fraction"] > 0.6  # the projector is to the right
    assert 0.0 < figures["hole_fraction"] < 0.5  # type: ignore[operator]
    assert figures["edge_pixels"] > 100  # type: ignore[operator]


def test_time_of_flight_crops_and_the_legacy_model_differ_at_edges() -> None:
    new, cam = ss.rendered_frames("kinect2_qhd", 4, seed=2, crops=True)
    old, _ = ss.rendered_frames("kinect2_qhd", 4, seed=2, noise=ss.LEGACY_KINECT2, crops=True)
    assert new and all(f.shape[0] >= 16 for f in new)
    a, b = ss.summary(ss.measure(new, cam)), ss.summary(ss.measure(old, cam))
    assert a["flying_fraction"] < b["flying_fraction"]  # type: ignore[operator]
    assert a["edge_hole_fraction"] > b["edge_hole_fraction"]  # type: ignore[operator]


def test_png_folder_gives_the_figures_of_the_frames(
    tmp_path: Path, vga: tuple[list[np.ndarray], ss.Camera]
) -> None:
    frames, cam = vga
    for i, f in enumerate(frames):
        cv2.imwrite(str(tmp_path / f"{i:03d}.png"), np.round(f * 1000).astype(np.uint16))
    cv2.imwrite(str(tmp_path / "mask.png"), np.zeros((8, 8), np.uint8))  # skipped: 8-bit
    loaded = ss.load_frames(tmp_path)
    assert len(loaded) == len(frames)
    assert ss.summary(ss.measure(loaded, cam)) == ss.summary(ss.measure(frames, cam))
    out = tmp_path / "fig.json"
    code = ss.main([str(tmp_path), "--fx", "525", "--json", str(out)])
    assert code == 0 and json.loads(out.read_text())["frames"] == len(frames)


def test_bad_input_is_named(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert ss.main([str(tmp_path / "nothing")]) == 2
    assert "nothing: no such folder" in capsys.readouterr().err
    assert ss.main([str(tmp_path)]) == 2
    assert "no 16-bit depth images" in capsys.readouterr().err
    assert ss.main(["--render", "kinect9"]) == 2
    assert "'kinect9'" in capsys.readouterr().err
    with pytest.raises(ValueError, match="frame 0: expected a 2-D depth image"):
        ss.measure([np.zeros((2, 2, 2))], ss.Camera(1, 1, 0, 0))


def test_plane_fit_in_inverse_depth_recovers_a_tilted_plane() -> None:
    rng = np.random.default_rng(0)
    u, v = rng.uniform(0, 640, 2000), rng.uniform(0, 480, 2000)
    w = 1e-4 * u - 3e-4 * v + 0.4
    w[:300] += rng.uniform(0.05, 0.5, 300)  # outliers nearer than the plane
    fit = ss.fit_plane_inverse(u, v, w, rng)
    assert fit is not None
    coef, inliers = fit
    assert coef == pytest.approx([1e-4, -3e-4, 0.4], abs=1e-7)
    assert inliers[300:].all() and not inliers[:300].any()


@pytest.mark.skipif(
    not (REALDATA / "five_people" / "depth_mm.png").is_file(),
    reason="the real Kinect v1 frame (five_people) is not here; set ROBOTAPP_REALDATA",
)
def test_real_kinect1_frame_shows_quantisation_growing_with_z_squared() -> None:
    frames = ss.load_frames(REALDATA / "five_people")
    figures = ss.summary(ss.measure(frames, ss.Camera(525.0, 525.0, 319.5, 239.5)))
    floor = figures["noise_mm"]["floor"]  # type: ignore[index]
    for key, (_, step, _) in floor.items():
        z = float(key.split("-")[0]) + 0.25
        if z > 2.5:
            assert step == pytest.approx(StructuredLightNoise().step_inv * 1e3 * z * z, rel=0.1)
    assert figures["shadow_left_of_near_fraction"] > 0.6
