"""``robotapp check-real DIR`` (robotapp/tools/realdata_check.py): on a folder of synthetic
frames laid out as the real ones (always), and on the developers' real frames beside the
repository (skipped when they are absent)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from robotapp.cli import main
from robotapp.common.types import Pose2D
from robotapp.drivers.playback.recording import encode_depth_mm, write_depth_png
from robotapp.resources import SHIPPED_MODEL
from robotapp.tools.realdata_check import FIVE_PEOPLE_PLANE, NICR_SD, plane_mount
from robotapp.world.noise import Kinect2Noise
from robotapp.world.render import DepthRenderer
from robotapp.world.spec import PersonState, SensorSpec, WallSpec
from tests.helpers import REALDATA

ROOT = Path(__file__).resolve().parents[1]
KINECT1 = {"width": 640, "height": 480, "fx": 525.0, "fy": 525.0, "cx": 319.5, "cy": 239.5}
WALLS = (WallSpec((-1.0, 2.2), (12.0, 2.2), 3.0), WallSpec((-1.0, -2.2), (12.0, -2.2), 3.0))

pytestmark = pytest.mark.skipif(not SHIPPED_MODEL.is_file(), reason="no models/detector.onnx")


def pedestrian(pid: int, x: float, y: float) -> PersonState:
    return PersonState(pid, "pedestrian", x, y, math.pi, 0.0, 0.0, 1.75, pid)


def render(sensor: SensorSpec, people: list[PersonState], k: int = 0, walls=WALLS):
    renderer = DepthRenderer(sensor, walls, (), 7, noise=Kinect2Noise(band_fraction=0.0))
    return renderer.render(Pose2D(), people, k)


def write_pgm(path: Path, depth_m: np.ndarray) -> None:
    units = encode_depth_mm(depth_m)
    h, w = units.shape
    path.write_bytes(f"P5\n{w} {h}\n65535\n".encode() + units.astype(">u2").tobytes())


def synthetic_folder(root: Path) -> Path:
    """five_people (2 pedestrians, the mount of its plane), urfd (4 frames 054-060 of a man
    walking), nicr (a segmented standing crop and a wall crop at the 512x424 scale)."""
    height, pitch, _ = plane_mount(FIVE_PEOPLE_PLANE)
    five = SensorSpec(**KINECT1, mount_height_m=height, mount_pitch_deg=pitch, noise="kinect2")
    (root / "five_people").mkdir(parents=True)
    two = [pedestrian(1, 3.0, 0.8), pedestrian(2, 4.5, -0.7)]
    frame = render(five, two).depth_m
    write_depth_png(root / "five_people" / "depth_mm.png", encode_depth_mm(frame))
    urfd = SensorSpec(**KINECT1, mount_height_m=1.0, mount_pitch_deg=4.0, noise="kinect2")
    (root / "urfd_fall01_cam0").mkdir()
    for k, name in enumerate((54, 56, 58, 60)):
        depth = render(urfd, [pedestrian(1, 4.0 - 0.1 * k, -0.3)], k).depth_m
        write_depth_png(root / "urfd_fall01_cam0" / f"{name:03d}.png", encode_depth_mm(depth))
    sd = SensorSpec(
        width=NICR_SD.width,
        height=NICR_SD.height,
        fx=NICR_SD.fx,
        fy=NICR_SD.fy,
        cx=NICR_SD.cx,
        cy=NICR_SD.cy,
        noise="kinect2",
    )
    patches = root / "nicr_kinect2_patches" / "multitask_samples"
    patches.mkdir(parents=True)
    shot = render(sd, [pedestrian(1, 3.5, 0.0)], walls=())
    person = np.where(shot.label_image == 1, shot.depth_m, 0.0)
    rows, cols = np.flatnonzero(person.any(axis=1)), np.flatnonzero(person.any(axis=0))
    write_pgm(patches / "standing01.pgm", person[rows[0] : rows[-1] + 1, cols[0] : cols[-1] + 1])
    wall = render(sd, [], walls=(WallSpec((2.5, -3.0), (2.5, 3.0), 3.0),)).depth_m
    write_pgm(patches / "negative01.pgm", wall[100:260, 200:260])
    return root


def test_check_real_on_synthetic_frames_reports_every_frame_and_the_goals(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    folder = synthetic_folder(tmp_path / "frames")
    out = tmp_path / "report.json"
    assert main(["check-real", str(folder), "--json", str(out), "--threads", "1"]) == 0
    text = capsys.readouterr().out
    report = json.loads(out.read_text())
    five = report["summary"]["five_people"]
    assert five["pedestrians"] == 2 and five["on_walls"] == 0
    (line,) = report["frames"]["five_people"]
    assert line["floor_accepted"]
    for det, (x, y) in zip(
        sorted(line["detections"], key=lambda d: d["position"][0]),
        [(3.0, 0.8), (4.5, -0.7)],
        strict=True,
    ):
        assert math.dist(det["position"], (x, y)) < 0.4  # the base frame: the robot at 0
    urfd = report["summary"]["urfd_fall01_cam0"]
    assert [x["frame"] for x in report["frames"]["urfd_fall01_cam0"]] == [
        "054",
        "056",
        "058",
        "060",
    ]
    assert urfd["of_054_082"] == 4 and urfd["detected_054_082"] >= 3
    assert urfd["track_ids_while_walking"] == 1 and urfd["non_person_tracks_over_1s"] == 0
    nicr = {x["patch"]: x for x in report["frames"]["nicr_kinect2_patches"]}
    assert nicr["standing01"]["class"] == "pedestrian" and nicr["standing01"]["score"] >= 0.9
    assert nicr["negative01"]["best_person_score"] < 0.9
    assert report["summary"]["nicr_kinect2_patches"]["goal_upright"]
    assert report["missing"] == []
    assert "urfd 054: pedestrian" in text and "summary:" in text


def test_check_real_names_what_is_missing_and_refuses_an_empty_folder(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["check-real", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "five_people/depth_mm.png" in err and "urfd_fall01_cam0/" in err
    assert main(["check-real", str(tmp_path / "nowhere")]) == 2
    assert "no such folder" in capsys.readouterr().err


def test_the_floor_plane_gives_the_mount() -> None:
    height, pitch, roll = plane_mount(FIVE_PEOPLE_PLANE)
    assert abs(height - 1.27) < 0.01 and abs(pitch - 4.4) < 0.05 and abs(roll) < 1.0
    assert plane_mount((0.0, 1.0, 0.0, -1.5)) == (1.5, 0.0, 0.0)


def test_check_real_on_the_real_frames(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    if not REALDATA.is_dir():
        pytest.skip(
            f"real-data check: {REALDATA} (developer data, not in the repository) is absent"
        )
    out = tmp_path / "real.json"
    assert main(["check-real", str(REALDATA), "--json", str(out)]) == 0
    report = json.loads(out.read_text())
    frames = report["frames"]
    assert len(frames["urfd_fall01_cam0"]) == 49 and len(frames["five_people"]) == 1
    urfd = report["summary"]["urfd_fall01_cam0"]
    # what the canonical camera gave (docs/perception.md, "Real depth check")
    assert urfd["goal_054_082"] and urfd["track_ids_while_walking"] == 1
    assert urfd["non_person_tracks_over_1s"] == 0
    assert report["summary"]["five_people"]["on_walls"] == 0
    assert report["summary"]["nicr_kinect2_patches"]["standing_pedestrian"] == 4
