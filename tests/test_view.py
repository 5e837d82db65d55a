"""The operator view (robotapp/view, docs/view.md): the replay's video, where a frame
draws tracks, the events timeline and the errors."""

from __future__ import annotations

import json
import sys
import tomllib
from pathlib import Path

import imageio  # the 'view' extra, installed by make setup: a missing one fails here
import numpy as np
import pytest

from robotapp import cli
from robotapp.common.classes import CLASSES
from robotapp.common.types import CameraMount, DepthFrame, Intrinsics, Pose2D
from robotapp.drivers.playback.recording import RecordingReader
from robotapp.perception.detection.encoding import jet_encode
from robotapp.perception.pipeline import ProposalPipelineConfig
from robotapp.perception.types import PeopleEstimate, TrackedPerson
from robotapp.tools.datasets.synth import RecordingSink, synthesise
from robotapp.tools.replay import replay
from robotapp.view.draw import (
    ViewStyle,
    depth_box_to_view,
    draw_view,
    ellipse_points,
    view_layout,
    world_to_map,
)
from robotapp.view.errors import MissingExtraError, ViewError
from robotapp.view.frame import (
    ViewFrame,
    ViewState,
    events_origin,
    frame_event_time,
    load_events,
)
from robotapp.view.video import VideoWriter
from robotapp.world.scenario import parse_scenario
from tests.helpers import SMALL_SENSOR

ROOT = Path(__file__).resolve().parents[1]
SHIPPED_MODEL = ROOT / "models" / "detector.onnx"
#: 6 frames of a person walking towards the robot, at a fifth of qHD
SCENE = (
    """
name = "view_small"
duration_s = 1.2
fps = 5.0
seed = 3
"""
    + SMALL_SENSOR
    + """
[[people]]
class = "walker"
path = [[3.0, 0.3], [2.2, -0.2]]
speed_mps = 0.6
"""
)
EVENTS = [
    {"t": 0.0, "event": "started", "config": "sim.toml", "wall": "2025-01-01T00:00:00.000+00:00"},
    {"t": 0.2, "event": "state", "from": "waiting", "to": "observing"},
    {"t": 0.6, "event": "state", "from": "observing", "to": "deciding"},
    {"t": 0.6, "event": "state", "from": "deciding", "to": "announcing"},
    {
        "t": 0.6,
        "event": "decision",
        "track_id": 1,
        "class": "walker",
        "probability": 0.97,
        "goal": "elevator",
        "speed_mps": 0.3,
        "waited_s": 4.0,
    },
    {"t": 0.7, "event": "say", "text": "Please follow me to the elevator."},
    {"t": 3.6, "event": "state", "from": "announcing", "to": "guiding"},
    {"t": 20.0, "event": "state", "from": "guiding", "to": "arrived"},
    {"t": 20.0, "event": "arrived", "goal": "elevator"},
    {"t": 20.1, "event": "say", "text": "Here is the elevator."},
    {"t": 25.0, "event": "state", "from": "arrived", "to": "returning"},
    {"t": 40.0, "event": "state", "from": "returning", "to": "waiting"},
    {"t": 40.0, "event": "home"},
]


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("view") / "walker"
    scenario = parse_scenario(tomllib.loads(SCENE), "view_small.toml")
    synthesise(scenario, RecordingSink(out, scenario))
    return out


def write_events(path: Path, events: list[dict[str, object]]) -> Path:
    path.write_text("".join(json.dumps(e) + "\n" for e in events))
    return path


# -- the replay -------------------------------------------------------------------------------


def test_replay_writes_one_video_frame_per_recorded_frame(recording: Path, tmp_path: Path) -> None:
    out = tmp_path / "walker.mp4"
    seen: list[tuple[int, int]] = []
    count = replay(
        recording,
        out,
        write_events(tmp_path / "events.jsonl", EVENTS),
        perception=ProposalPipelineConfig(model=str(SHIPPED_MODEL)),
        progress=lambda done, total: seen.append((done, total)),
    )
    recorded = len(RecordingReader(recording))
    assert recorded == 6 and count == recorded and seen[-1] == (6, 6)
    with imageio.get_reader(out, "ffmpeg") as reader:  # decoded: every frame counted
        frames = [frame for frame in reader.iter_data()]
    assert len(frames) == recorded
    assert frames[0].shape == (540, 1280, 3)
    assert out.stat().st_size > 20_000  # six 1280x540 frames of real content
    assert frames[0].std() > 20  # not one flat colour
    assert sorted(p.name for p in tmp_path.iterdir()) == ["events.jsonl", "walker.mp4"]


def test_cli_view_end_to_end_and_its_bad_input(
    recording: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "view.mp4"
    events = write_events(tmp_path / "events.jsonl", EVENTS)
    args = ["view", str(recording), "--events", str(events), "--out", str(out)]
    assert cli.main(args) == 0  # the shipped model, default options
    assert "6 frames" in capsys.readouterr().out and out.stat().st_size > 20_000
    config = str(ROOT / "config" / "sim.toml")  # [perception], [tracking], [guidance], ...
    assert cli.main([*args, "--config", config, "--events-offset", "0.5"]) == 0
    assert "6 frames" in capsys.readouterr().out

    bad = tmp_path / "bad.jsonl"
    bad.write_text(json.dumps(EVENTS[0]) + "\n" + json.dumps(EVENTS[1]) + "\n{not json\n")
    missing_out = tmp_path / "never.mp4"
    assert cli.main(["view", str(recording), "--events", str(bad), "--out", str(missing_out)]) == 2
    assert f"{bad}:3: not valid JSON" in capsys.readouterr().err
    assert not missing_out.exists()

    gone = tmp_path / "no-such-recording"
    assert cli.main(["view", str(gone), "--out", str(missing_out)]) == 2
    assert f"{gone}: no such recording" in capsys.readouterr().err
    assert cli.main(["view", str(recording), "--out", str(tmp_path / "view.avi")]) == 2
    assert ".mp4" in capsys.readouterr().err


def test_video_writer_leaves_nothing_behind_on_an_error(tmp_path: Path) -> None:
    out = tmp_path / "broken.mp4"
    frame = np.zeros((64, 96, 3), np.uint8)
    with pytest.raises(RuntimeError), VideoWriter(out, 5.0) as video:
        video.write(frame)
        video.write(frame)
        raise RuntimeError("the drawing failed")
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(ValueError, match="must be even"), VideoWriter(out, 5.0) as video:
        video.write(np.zeros((63, 96, 3), np.uint8))
    with pytest.raises(ViewError, match="no frame"), VideoWriter(out, 5.0):
        pass
    assert list(tmp_path.iterdir()) == []


def test_a_missing_imageio_ffmpeg_says_what_to_install(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)  # its import now fails
    with pytest.raises(MissingExtraError, match=r"imageio-ffmpeg.*pip install 'robotapp\[view\]'"):
        VideoWriter(tmp_path / "x.mp4", 5.0)
    assert list(tmp_path.iterdir()) == []


# -- one drawn frame ----------------------------------------------------------------------------

INTRINSICS = Intrinsics(width=192, height=108, fx=108.1372, fy=108.1372, cx=95.95, cy=53.95)


def scripted_view(odom: Pose2D, decision: dict[str, object] | None = None) -> ViewFrame:
    """A frame 3 m deep everywhere with one walker track at a known box and position."""
    depth = np.full((INTRINSICS.height, INTRINSICS.width), 3.0, np.float32)
    probs = np.array([0.01, 0.02, 0.02, 0.02, 0.03, 0.90])
    track = TrackedPerson(
        track_id=7,
        position=(odom.x + 2.0, odom.y + 1.0),
        position_cov=np.array([[0.04, 0.01], [0.01, 0.02]]),
        velocity=(-0.5, 0.0),
        velocity_cov=np.eye(2) * 0.1,
        class_probs=probs,
        age_frames=5,
        is_matched=True,
        is_occluded=False,
        box=(40.0, 20.0, 90.0, 100.0),
        last_label=5,
        last_score=0.95,
    )
    frame = DepthFrame(4, 0.8, depth, INTRINSICS, CameraMount(z=1.0), odom)
    estimate = PeopleEstimate(seq=4, stamp=0.8, odom=odom, people=(track,))
    return ViewFrame(frame, estimate, None, "observing", "", decision, 0.8)


def test_the_track_box_is_drawn_where_the_track_is() -> None:
    style = ViewStyle()
    view = scripted_view(Pose2D(0.0, 0.0, 0.0))
    image = draw_view(view, style=style)
    assert image.shape == (540, 1280, 3) and image.dtype == np.uint8
    layout = view_layout(style, INTRINSICS.width, INTRINSICS.height)
    x1, y1, x2, y2 = depth_box_to_view(view.estimate.people[0].box, layout)
    # the qHD-fifth image is drawn 4x: (40, 20) -> (0 + 4 * 40, 48 + 4 * 20)
    assert (x1, y1, x2, y2) == (160, 128, 360, 448)
    walker = np.array(style.colour("walker"))
    assert CLASSES[view.estimate.people[0].label_index] == "walker"
    for y in range(y1 + 4, y2 - 3, 7):  # left and right edges
        assert (image[y, x1] == walker).all(), (x1, y)
        assert (image[y, x2] == walker).all(), (x2, y)
    for x in range(x1 + 4, x2 - 3, 7):  # top and bottom edges
        assert (image[y1, x] == walker).all(), (x, y1)
        assert (image[y2, x] == walker).all(), (x, y2)
    # inside the box nothing is drawn: the jet colour of 3 m
    jet_3m = jet_encode(np.full((1, 1), 3.0, np.float32))[0, 0]
    inside = image[y1 + 20 : y2 - 20, x1 + 20 : x2 - 20].reshape(-1, 3)
    assert (inside == jet_3m).all()
    assert not (inside == walker).all(axis=1).any()


def test_the_map_draws_the_track_where_its_position_maps() -> None:
    style = ViewStyle()
    odom = Pose2D(1.0, 0.5, 0.3)
    view = scripted_view(odom)
    image = draw_view(view, style=style)
    layout = view_layout(style, INTRINSICS.width, INTRINSICS.height)
    track = view.estimate.people[0]
    px, py = world_to_map(track.position, (odom.x, odom.y), layout)
    # centred on the robot: map centre (768 + 512 / 2, 48 + 492 / 2), 492 px / 12 m;
    # the track is 2 m ahead (up) and 1 m to the left
    k = 492 / 12
    assert (px, py) == (round(1024 - 1.0 * k), round(294 - 2.0 * k))
    walker = np.array(style.colour("walker"))
    assert (image[py, px] == walker).all()
    assert (image[py - 2 : py + 3, px - 2 : px + 3] == walker).all()  # the dot
    # the mirror image behind the robot is empty map
    assert not (image[294 + (294 - py), 1024 + (1024 - px)] == walker).all()


def test_the_decided_goal_route_is_highlighted() -> None:
    style = ViewStyle()
    layout = view_layout(style, INTRINSICS.width, INTRINSICS.height)
    # the middle of the elevator route's long leg, (0.8, -1.0) -> (3.5, -0.9)
    x, y = world_to_map((2.15, -0.95), (0.0, 0.0), layout)
    plain = draw_view(scripted_view(Pose2D()), style=style)
    decided = draw_view(scripted_view(Pose2D(), {"goal": "elevator", "track_id": 7}), style=style)
    highlight = np.array(style.route_highlight)
    assert (decided[y, x] == highlight).all()
    assert not (plain[y, x] == highlight).all()


def test_ellipse_points_are_the_two_sigma_ellipse() -> None:
    points = ellipse_points((1.0, 2.0), np.diag([4.0, 1.0]), sigmas=2.0, n=4)
    assert np.allclose(np.abs(points - [1.0, 2.0]).max(axis=0), [4.0, 2.0])
    angle = np.radians(30.0)
    rot = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    cov = rot @ np.diag([4.0, 1.0]) @ rot.T
    ring = ellipse_points((0.0, 0.0), cov, n=360)
    # every point has Mahalanobis distance 2
    d2 = np.einsum("ni,ij,nj->n", ring, np.linalg.inv(cov), ring)
    assert np.allclose(d2, 4.0)
    assert np.isclose(np.linalg.norm(ring, axis=1).max(), 4.0, atol=1e-3)


def test_style_refuses_odd_sizes() -> None:
    with pytest.raises(ValueError, match="even"):
        ViewStyle(width=1279)


# -- events ---------------------------------------------------------------------------------------


def test_view_state_follows_the_events_at_given_times() -> None:
    state = ViewState(EVENTS)
    state.events_until(0.1)
    assert (state.state, state.said, state.decision) == ("", "", None)
    state.events_until(0.2)
    assert state.state == "observing"
    applied = state.events_until(0.65)
    assert [e["event"] for e in applied] == ["state", "state", "decision"]
    assert state.state == "announcing" and state.said == ""
    assert state.decision == {
        "track_id": 1,
        "class": "walker",
        "probability": 0.97,
        "goal": "elevator",
        "speed_mps": 0.3,
        "waited_s": 4.0,
    }
    state.events_until(10.0)
    assert state.state == "guiding" and state.said == "Please follow me to the elevator."
    state.events_until(30.0)
    assert state.state == "returning" and state.said == "Here is the elevator."
    assert state.decision is not None and state.decision["goal"] == "elevator"
    state.events_until(41.0)
    assert state.state == "waiting" and state.decision is None  # back home: nobody decided
    assert state.said == "Here is the elevator."
    state.events_until(0.7)  # back in time: the state at 0.7 again
    assert state.state == "announcing" and state.said == "Please follow me to the elevator."
    assert state.decision is not None


def test_view_state_applies_single_events_of_the_app() -> None:
    state = ViewState()
    state.apply({"t": 1.0, "event": "behaviour", "state": "blocked", "previous": "guiding"})
    state.apply({"t": 1.1, "event": "say", "text": "Excuse me, please let me pass."})
    state.apply({"t": 1.2, "event": "camera_failed", "error": "x", "retry_in_s": 1.0})
    assert (state.state, state.said) == ("blocked", "Excuse me, please let me pass.")
    with pytest.raises(ViewError, match=r"event 1: 't' = 0\.5 is earlier"):
        ViewState([{"t": 1.0, "event": "say", "text": "a"}, {"t": 0.5, "event": "home"}])


def test_frames_line_up_with_the_started_event() -> None:
    events = [{"t": 0.0, "event": "x"}, {"t": 0.8, "event": "started", "wall": "w"}]
    assert events_origin(events) == 0.8
    assert events_origin(events[:1]) == 0.0
    assert frame_event_time(12.5, 10.0, 0.8) == pytest.approx(3.3)
    assert frame_event_time(12.5, 10.0, 0.8, offset_s=-1.0) == pytest.approx(2.3)


def test_load_events_names_the_bad_line(tmp_path: Path) -> None:
    good = json.dumps(EVENTS[1])
    path = tmp_path / "events.jsonl"
    path.write_text(f"{json.dumps(EVENTS[0])}\n\n{good}\n")
    assert [e["event"] for e in load_events(path)] == ["started", "state"]
    path.write_text(f"{good}\n{good[:-5]}")  # an interrupted last write: dropped
    assert len(load_events(path)) == 1
    cases = {
        f"{good}\n{good[:-5]}\n{good}\n": ":2: not valid JSON",
        f'{good}\n{{"event": "say"}}\n': ":2: 't' must be a finite number",
        f'{good}\n{{"t": 1.0, "event": 3}}\n': ":2: 'event' must be a string",
        f"{good}\n[1, 2]\n": ":2: expected a JSON object",
        f'{good}\n{{"t": 0.0, "event": "started"}}\n': ":2: 't' = 0.0 is earlier",
    }
    for text, message in cases.items():
        path.write_text(text)
        with pytest.raises(ViewError) as err:
            load_events(path)
        assert str(err.value).startswith(f"{path}{message}"), str(err.value)
    with pytest.raises(ViewError, match="events file not found"):
        load_events(tmp_path / "none.jsonl")
