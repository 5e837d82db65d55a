"""The Foxglove channels as ROS tools expect them (robotapp/view/topics.py), and
``[view] mcap``: the live view's channels kept in an MCAP file that the ``mcap`` package
reads back (a simulated run, a dry run ended by SIGTERM, the live view's own thread)."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

from robotapp.common.geometry import base_from_optical
from robotapp.common.types import CameraMount, DepthFrame, Pose2D
from robotapp.view.config import ViewConfig
from robotapp.view.frame import ViewFrame
from robotapp.view.live import LiveView
from robotapp.view.topics import (
    BASE_FRAME,
    ODOM_FRAME,
    OPTICAL_FRAME,
    TOPIC_SCHEMAS,
    depth_millimetres,
    quaternion_from_matrix,
)
from tests.test_view import INTRINSICS, scripted_view

REPO = Path(__file__).resolve().parents[1]
ROBOTAPP = Path(sys.executable).with_name("robotapp")


def read_mcap(path: Path) -> tuple[dict[str, str], dict[str, list[tuple[int, Any]]]]:
    """(topic -> schema name, topic -> [(log time, decoded message)]) of an MCAP file,
    read with the summary (a file without its footer fails here) and CRCs checked."""
    with path.open("rb") as f:
        reader = make_reader(f, validate_crcs=True, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary is not None, f"{path}: no summary section (not finished)"
        schemas = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
        messages: dict[str, list[tuple[int, Any]]] = {}
        for _, channel, message, decoded in reader.iter_decoded_messages():
            messages.setdefault(channel.topic, []).append((message.log_time, decoded))
    return schemas, messages


def _quaternion_matrix(x: float, y: float, z: float, w: float) -> np.ndarray:
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def _transforms(message: Any) -> dict[tuple[str, str], Any]:
    return {(t.parent_frame_id, t.child_frame_id): t for t in message.transforms}


def check_frames(messages: dict[str, list[tuple[int, Any]]], width: int, height: int) -> None:
    """/tf has odom -> base_link and base_link -> the optical frame in every message; the
    images and the calibration are in the optical frame, at the same stamp per frame; the
    raw depth decodes to the frame's size."""
    tf = messages["/tf"]
    assert tf
    for _, message in tf:
        assert set(_transforms(message)) == {
            (ODOM_FRAME, BASE_FRAME),
            (BASE_FRAME, OPTICAL_FRAME),
        }
    raw = [m for _, m in messages["/depth/raw"]]
    info = [m for _, m in messages["/depth/camera_info"]]
    depth = [m for _, m in messages["/depth"]]
    assert raw and len(raw) == len(info) == len(depth) == len(tf)
    for image, calibration, jet in zip(raw, info, depth, strict=True):
        assert image.frame_id == calibration.frame_id == jet.frame_id == OPTICAL_FRAME
        # (each schema decodes into its own protobuf classes: compare the fields)
        stamps = {(m.timestamp.seconds, m.timestamp.nanos) for m in (image, calibration, jet)}
        assert len(stamps) == 1
        assert (image.width, image.height, image.encoding) == (width, height, "16UC1")
        assert image.step == 2 * width and len(image.data) == 2 * width * height
        assert (calibration.width, calibration.height) == (width, height)
        assert calibration.distortion_model == "plumb_bob" and list(calibration.D) == [0.0] * 5
        pixels = np.frombuffer(image.data, "<u2").reshape(height, width)
        assert pixels.max() <= 65535 and pixels.size == width * height


# -- the frames and the camera's messages ------------------------------------------------


@pytest.mark.parametrize(
    "mount",
    [
        CameraMount(),
        CameraMount(x=0.1, y=-0.05, z=1.1, pitch=0.3),
        CameraMount(roll=0.2, pitch=-0.4, yaw=2.9),
        CameraMount(roll=math.pi, pitch=0.0, yaw=math.pi / 2),
        CameraMount(roll=-3.0, pitch=1.2, yaw=-2.0),
    ],
)
def test_the_optical_frames_quaternion_is_the_mounts_rotation(mount: CameraMount) -> None:
    rotation, _ = base_from_optical(mount)
    q = quaternion_from_matrix(rotation)
    assert math.isclose(float(np.linalg.norm(q)), 1.0, rel_tol=1e-12) and q[3] >= 0
    np.testing.assert_allclose(_quaternion_matrix(*q), rotation, atol=1e-12)


def test_the_level_camera_has_the_ros_optical_rotation() -> None:
    """A level camera: optical z along the base's x, optical x along -y (REP 103), the
    quaternion every ROS camera driver publishes for its optical frame."""
    q = quaternion_from_matrix(base_from_optical(CameraMount())[0])
    np.testing.assert_allclose(q, (-0.5, 0.5, -0.5, 0.5), atol=1e-12)


def test_raw_depth_is_millimetres_with_zero_for_no_reading() -> None:
    depth = np.array([[0.0, np.nan, np.inf, -1.0], [3.0, 0.5004, 0.0001, 70.0]], np.float32)
    mm = depth_millimetres(depth)
    assert mm.dtype == np.dtype("<u2") and mm.shape == depth.shape
    assert mm.tolist() == [[0, 0, 0, 0], [3000, 500, 1, 65535]]


def test_an_mcap_path_must_be_an_mcap_file() -> None:
    with pytest.raises(ValueError, match=r"\.mcap"):
        ViewConfig(mcap="run.mp4")


# -- the live view's MCAP file ------------------------------------------------------------


def _view_at(stamp: float, odom: Pose2D) -> ViewFrame:
    base = scripted_view(odom)
    frame = base.frame
    moved = DepthFrame(
        int(stamp * 100), stamp, frame.depth, frame.intrinsics, frame.mount, frame.odom
    )
    return ViewFrame(moved, base.estimate, None, base.state, base.said, base.decision, stamp)


def test_the_live_view_writes_its_channels_to_mcap_without_a_server(tmp_path: Path) -> None:
    """[view] mcap alone: no server; every topic in the file with its foxglove schema;
    lossless, one frame per period of the frames' own time (4 Hz: stamps 0, 0.25, ...);
    each message stamped with the frame's time; the file has its name only when done."""
    path = tmp_path / "view.mcap"
    live = LiveView(ViewConfig(mcap=str(path), rate_hz=4.0), lossless=True, epoch_offset=1000.0)
    live.start()
    try:
        assert live.port is None  # no server
        for k in range(16):  # 0 .. 1.875 s, 8 frames/s
            live.offer(_view_at(0.125 * k, Pose2D(0.1 * k, 0.0, 0.5)))
        assert not path.exists()  # being written under its temporary name
        assert list(tmp_path.glob(".view.*.partial.mcap"))
    finally:
        live.stop()
    assert live.mcap_written == path and live.errors == 0
    assert list(tmp_path.iterdir()) == [path]  # the temporary file became the file
    schemas, messages = read_mcap(path)
    assert schemas == TOPIC_SCHEMAS
    assert live.published == 8 and live.skipped == 8  # the last frame too: lossless
    times = [t for t, _ in messages["/tf"]]
    assert times == [round((1000.0 + 0.25 * k) * 1e9) for k in range(8)]
    for topic in TOPIC_SCHEMAS:
        if topic != "/guidance":
            assert [t for t, _ in messages[topic]] == times, topic
    check_frames(messages, INTRINSICS.width, INTRINSICS.height)
    _, image = messages["/depth/raw"][0]
    pixels = np.frombuffer(image.data, "<u2").reshape(INTRINSICS.height, INTRINSICS.width)
    assert (pixels == 3000).all()  # the scripted frame is 3 m deep everywhere
    _, calibration = messages["/depth/camera_info"][0]
    assert list(calibration.K) == pytest.approx(
        [INTRINSICS.fx, 0, INTRINSICS.cx, 0, INTRINSICS.fy, INTRINSICS.cy, 0, 0, 1]
    )
    assert list(calibration.P) == pytest.approx(
        [INTRINSICS.fx, 0, INTRINSICS.cx, 0, 0, INTRINSICS.fy, INTRINSICS.cy, 0, 0, 0, 1, 0]
    )
    odom_base = _transforms(messages["/tf"][2][1])[(ODOM_FRAME, BASE_FRAME)]
    assert odom_base.translation.x == pytest.approx(0.4)  # 0.5 s: frame 4, x = 0.4 m
    assert odom_base.rotation.z == pytest.approx(math.sin(0.25))
    base_optical = _transforms(messages["/tf"][0][1])[(BASE_FRAME, OPTICAL_FRAME)]
    assert base_optical.translation.z == pytest.approx(1.0)  # the scripted mount
    _, log = messages["/guidance"][0]
    assert log.message == "state: observing"


def test_an_mcap_that_cannot_be_written_is_a_clear_error(tmp_path: Path) -> None:
    from robotapp.view.errors import McapError

    blocker = tmp_path / "file"
    blocker.write_text("")
    live = LiveView(ViewConfig(mcap=str(blocker / "view.mcap")))
    with pytest.raises(McapError, match=r"view\.mcap"):
        live.start()


# -- a whole run --------------------------------------------------------------------------


def test_a_simulated_run_keeps_its_view_in_mcap(tmp_path: Path) -> None:
    """robotapp simulate with only [view] mcap (no live view, no video): the file has every
    channel, the frames of /tf, the raw depth at the scenario camera's size."""
    from robotapp.cli import main

    out, events = tmp_path / "sim.mcap", tmp_path / "events.jsonl"
    code = main(
        [
            "simulate",
            "config/scenarios/walker_approaches.toml",
            "--quiet",
            "--events",
            str(events),
            "--set",
            f"view.mcap={out}",
            "--set",
            "service.max_runtime_s=2",
        ]
    )
    assert code == 0
    records = [json.loads(x) for x in events.read_text().splitlines()]
    kinds = [e["event"] for e in records]
    assert "view_failed" not in kinds and "live_view" not in kinds
    written = next(e for e in records if e["event"] == "mcap")
    assert Path(written["path"]) == out and written["frames"] >= 5  # 5 Hz over 2 s
    schemas, messages = read_mcap(out)
    assert schemas == TOPIC_SCHEMAS
    assert len(messages["/tf"]) == written["frames"]
    _, calibration = messages["/depth/camera_info"][0]
    check_frames(messages, calibration.width, calibration.height)
    times = [t for t, _ in messages["/tf"]]
    assert times == sorted(times) and len(set(times)) == len(times)


def test_a_dry_run_ended_by_sigterm_leaves_a_finished_mcap(tmp_path: Path) -> None:
    """robotapp run (dry run, looping) with [view] mcap, ended by SIGTERM as systemd ends
    it: the app's shutdown finishes the file, which the mcap reader opens."""
    out, events = tmp_path / "run.mcap", tmp_path / "events.jsonl"
    command = [str(ROBOTAPP), "run", "--config", "config/dry-run.toml"]
    for setting in ("camera.loop=true", f"view.mcap={out}", f"logging.event_log={events}"):
        command += ["--set", setting]
    log = tmp_path / "run.log"  # a file, not a pipe: the run never waits on its output
    with log.open("w") as sink:
        process = subprocess.Popen(command, cwd=REPO, stdout=sink, stderr=subprocess.STDOUT)
        try:
            deadline = time.monotonic() + 90
            while not (events.exists() and '"started"' in events.read_text()):
                assert process.poll() is None, log.read_text()
                assert time.monotonic() < deadline, "the run did not start"
                time.sleep(0.2)
            time.sleep(2.5)  # frames reach the file
            assert not out.exists() and list(tmp_path.glob(".run.*.partial.mcap"))
            process.send_signal(signal.SIGTERM)
            process.wait(timeout=60)
        finally:
            if process.poll() is None:
                os.kill(process.pid, signal.SIGKILL)
                process.wait()
    assert process.returncode == 0, log.read_text()
    assert not list(tmp_path.glob(".run.*.partial.mcap"))
    schemas, messages = read_mcap(out)
    expected = {t: s for t, s in TOPIC_SCHEMAS.items() if t != "/guidance"}
    assert expected.items() <= schemas.items()
    _, calibration = messages["/depth/camera_info"][0]
    check_frames(messages, calibration.width, calibration.height)
    records = [json.loads(x) for x in events.read_text().splitlines()]
    assert next(e for e in records if e["event"] == "stopping")["reason"] == "SIGTERM"
    written = next(e for e in records if e["event"] == "mcap")
    assert Path(written["path"]) == out and written["frames"] == len(messages["/tf"]) > 0


def test_a_live_view_that_cannot_serve_still_keeps_its_mcap(tmp_path: Path) -> None:
    """The port taken: the live view fails (view_failed, what = live), the MCAP is still
    written - the operator view never loses more than the part that failed."""
    from robotapp.cli import main

    first = LiveView(ViewConfig(live=True, port=0))
    first.start()
    out, events = tmp_path / "run.mcap", tmp_path / "events.jsonl"
    try:
        code = main(
            [
                "run",
                "--config",
                "config/dry-run.toml",
                "--set",
                "view.live=true",
                "--set",
                f"view.port={first.port}",
                "--set",
                f"view.mcap={out}",
                "--set",
                f"logging.event_log={events}",
                "--set",
                "service.max_runtime_s=2",
            ]
        )
    finally:
        first.stop()
    assert code == 0
    records = [json.loads(x) for x in events.read_text().splitlines()]
    failed = [e for e in records if e["event"] == "view_failed"]
    assert [e["what"] for e in failed] == ["live"]
    assert "live_view" not in [e["event"] for e in records]
    _, messages = read_mcap(out)
    assert messages["/tf"] and messages["/depth/raw"]
