"""``robotapp detect``: offline perception on a recording (docs/detect.md).

The recording is the first seconds of config/scenarios/walker_approaches.toml rendered by
``robotapp synth``: a walker user comes from about 7 m towards the robot, which stands at
the origin. Compared within open3d's RANSAC jitter (a run is repeatable to about a
millimetre, not to the bit).
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import dataclasses
import io
import json
import math
import shutil
from collections.abc import Iterator
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
import pytest

from robotapp.cli import detect as detect_cmd
from robotapp.cli import simulate, synth
from robotapp.cli.common import Parser, load
from robotapp.common.classes import PERSON_CLASSES
from robotapp.common.types import Pose2D
from robotapp.drivers.playback.recording import RecordingReader
from robotapp.tools.detect import base_position, recording_frames
from tests.helpers import ROOT

SCENARIO = ROOT / "config" / "scenarios" / "walker_approaches.toml"
SECONDS = 4.0  # 60 frames at 15 frames/s; the walker is 7.2 m to 5.8 m away
WALKER_FROM_S = 0.6  # the detector finds the walker from about 0.5 s on
TOLERANCE = {"box": 2.0, "score": 0.02, "position": 0.03, "probability": 0.02, "velocity": 0.1}


@dataclasses.dataclass
class Run:
    code: int
    stdout: str
    stderr: str
    lines: list[dict[str, Any]]


def parse(*words: str, command: ModuleType = detect_cmd) -> argparse.Namespace:
    """``robotapp COMMAND WORDS`` parsed by a parser with only that command's subparser
    (the test needs no other command's module)."""
    parser = Parser(prog="robotapp")
    subparsers = parser.add_subparsers(dest="command", parser_class=Parser)
    command.add_parser(subparsers)
    args = parser.parse_args([command.NAME, *words])
    args.argv = [command.NAME, *words]
    return args


def detect(recording: Path | str, out: Path, *words: str) -> Run:
    """``robotapp detect RECORDING --out OUT WORDS`` in this process."""
    stdout, stderr = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        code = detect_cmd.run(parse(str(recording), "--out", str(out), *words))
    lines = [json.loads(t) for t in out.read_text().splitlines()] if out.is_file() else []
    return Run(code, stdout.getvalue(), stderr.getvalue(), lines)


@pytest.fixture(scope="module")
def walker(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``robotapp synth`` of the first SECONDS s of walker_approaches."""
    tmp = tmp_path_factory.mktemp("walker")
    text = SCENARIO.read_text()
    assert "duration_s = 18.0" in text
    scenario = tmp / "walker_approaches.toml"
    scenario.write_text(text.replace("duration_s = 18.0", f"duration_s = {SECONDS}"))
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        assert synth.run(parse(str(scenario), "-o", str(tmp / "rec"), command=synth)) == 0
    return tmp / "rec"


@pytest.fixture(scope="module")
def walker_run(walker: Path, tmp_path_factory: pytest.TempPathFactory) -> Run:
    return detect(walker, tmp_path_factory.mktemp("out") / "walker.jsonl")


def truth_walker(reader: RecordingReader, frame: int) -> dict[str, Any] | None:
    people = [p for p in reader[frame].truth["people"] if p["class"] == "walker"]
    return people[0] if people else None


def close(a: Any, b: Any, tolerance: float) -> bool:
    return bool(np.allclose(np.asarray(a, float), np.asarray(b, float), rtol=0, atol=tolerance))


def assert_same_lines(got: list[dict[str, Any]], want: list[dict[str, Any]]) -> None:
    """The same frames, detections and tracks, within the RANSAC jitter."""
    assert [(g["frame"], g["t"]) for g in got] == [(w["frame"], w["t"]) for w in want]
    for g, w in zip(got, want, strict=True):
        assert g.keys() == w.keys(), g["frame"]
        for key, ident in (("detections", "class"), ("tracks", "id")):
            mine = sorted(g[key], key=lambda o, i=ident: (o[i], o["position"]))
            theirs = sorted(w[key], key=lambda o, i=ident: (o[i], o["position"]))
            assert [o[ident] for o in mine] == [o[ident] for o in theirs], (g["frame"], key)
            for a, b in zip(mine, theirs, strict=True):
                assert a.keys() == b.keys()
                for field, value in a.items():
                    if field in TOLERANCE:
                        assert close(value, b[field], TOLERANCE[field]), (g["frame"], a, b)
                    else:
                        assert value == b[field], (g["frame"], a, b)


# -- what it finds ---------------------------------------------------------------------------


def test_it_finds_the_walker_user_where_the_truth_has_him_as_one_track(
    walker: Path, walker_run: Run
) -> None:
    reader = RecordingReader(walker)
    assert walker_run.code == 0, walker_run.stderr
    assert len(walker_run.lines) == len(reader) == round(15 * SECONDS)
    detected = 0
    in_view = 0
    for line in walker_run.lines:
        truth = truth_walker(reader, line["frame"])
        odom = reader[line["frame"]].odom
        if truth is None or not truth["in_fov"] or line["t"] < WALKER_FROM_S:
            continue
        in_view += 1
        for d in line["detections"]:
            assert d["class"] == "walker", line
            # detections: base frame; the truth: world frame
            assert math.dist(d["position"], base_position(truth["world"], odom)) < 0.4, line
        detected += bool(line["detections"])
        for track in line["tracks"]:
            assert math.dist(track["position"], truth["world"]) < 0.4, line
    assert in_view >= 50
    assert detected >= 0.9 * in_view
    ids = {t["id"] for line in walker_run.lines for t in line["tracks"]}
    assert len(ids) == 1
    last = walker_run.lines[-1]["tracks"]
    assert [t["class"] for t in last] == ["walker"] and last[0]["probability"] > 0.9
    assert last[0]["velocity"][0] < -0.2  # coming towards the robot (0.4 m/s)


def test_the_summary_names_the_frames_the_detections_per_class_and_the_tracks(
    walker_run: Run,
) -> None:
    (summary,) = walker_run.stdout.splitlines()
    n = sum(len(line["detections"]) for line in walker_run.lines)
    assert summary.startswith(f"detect: {len(walker_run.lines)} frames (0 skipped) in ")
    assert f"ms/frame; detections {n} (walker {n}); tracks 1 (#1 walker); written to " in summary
    assert walker_run.stderr == ""  # not a terminal: no progress bar


def test_every_line_follows_the_documented_schema(walker: Path, walker_run: Run) -> None:
    reader = RecordingReader(walker)
    width, height = reader.meta.intrinsics.width, reader.meta.intrinsics.height

    def number(value: Any, decimals: int) -> bool:
        return (
            isinstance(value, int | float)
            and not isinstance(value, bool)
            and (round(value, decimals) == value)
        )

    for k, line in enumerate(walker_run.lines):
        assert line.keys() == {"t", "frame", "detections", "tracks"}
        assert line["frame"] == k and line["t"] == round(reader[k].stamp, 6)
        for d in line["detections"]:
            assert d.keys() == {"box", "class", "score", "position"}
            x0, y0, x1, y1 = d["box"]
            assert all(number(v, 2) for v in d["box"])
            assert 0 <= x0 < x1 <= width and 0 <= y0 < y1 <= height
            assert d["class"] in PERSON_CLASSES
            assert number(d["score"], 4) and 0 <= d["score"] <= 1
            assert len(d["position"]) == 2 and all(number(v, 4) for v in d["position"])
        for t in line["tracks"]:
            assert t.keys() == {"id", "class", "probability", "position", "velocity"}
            assert isinstance(t["id"], int) and t["class"] in PERSON_CLASSES
            assert number(t["probability"], 4) and 0 <= t["probability"] <= 1
            for key in ("position", "velocity"):
                assert len(t[key]) == 2 and all(number(v, 4) for v in t[key])


def test_two_runs_give_the_same_lines(walker: Path, walker_run: Run, tmp_path: Path) -> None:
    again = detect(walker, tmp_path / "again.jsonl")
    assert_same_lines(again.lines, walker_run.lines)


def playback_frames(path: Path) -> list[Any]:
    """The frames the playback camera delivers (pace fast), as ``robotapp run`` gets them."""
    from robotapp.drivers.clock import MonotonicClock
    from robotapp.drivers.playback.camera import PlaybackCamera
    from robotapp.drivers.playback.config import PlaybackCameraConfig

    async def collect() -> list[Any]:
        camera = PlaybackCamera(PlaybackCameraConfig(path=str(path), pace="fast"), MonotonicClock())
        await camera.start()
        frames = [frame async for frame in camera.frames()]
        await camera.stop()
        return frames

    return asyncio.run(collect())


def test_the_frames_are_the_playback_cameras_and_the_lines_those_of_process(
    walker: Path, walker_run: Run
) -> None:
    """The frames detect builds are the playback camera's (but stamped with the recorded
    stamp), and its lines are what ``ProposalPipeline.process``, as the app's worker calls
    it, gives on them, with the pipeline built from the same configuration."""
    from robotapp.runtime.build import build_pipeline
    from robotapp.tools.detect import frame_json

    reader = RecordingReader(walker)
    played = playback_frames(walker)
    built = [item.frame for item in recording_frames(reader)]
    assert len(played) == len(built) == len(reader)
    for p, b, entry in zip(played, built, reader, strict=True):
        assert np.array_equal(p.depth, b.depth)
        assert (p.seq, p.source_stamp, p.intrinsics, p.mount, p.odom) == (
            b.seq,
            b.stamp,
            b.intrinsics,
            b.mount,
            b.odom,
        )
        assert b.stamp == entry.stamp
    config = load("dry-run", [])
    assert config is not None
    pipeline = build_pipeline(config)
    direct = []
    for p, entry in zip(played, reader, strict=True):
        estimate = pipeline.process(dataclasses.replace(p, stamp=p.source_stamp))
        direct.append(frame_json(entry, estimate))
    assert_same_lines(walker_run.lines, direct)


def moved_copy(recording: Path, out: Path, odom: Pose2D) -> Path:
    """The recording with every frame's odometry replaced by ``odom`` (same PNGs)."""
    out.mkdir()
    shutil.copy(recording / "recording.json", out / "recording.json")
    (out / "depth").symlink_to((recording / "depth").resolve())
    lines = []
    for text in (recording / "frames.jsonl").read_text().splitlines():
        obj = json.loads(text)
        obj["odom"] = [odom.x, odom.y, odom.yaw]
        lines.append(json.dumps(obj))
    (out / "frames.jsonl").write_text("\n".join(lines) + "\n")
    return out


def test_detections_are_in_the_base_frame_and_tracks_in_the_world_frame(
    walker: Path, walker_run: Run, tmp_path: Path
) -> None:
    """The same depth with the robot at another odometry pose: the same detections (the
    base frame moves with the robot), the tracks moved by that pose (the world frame)."""
    pose = Pose2D(2.0, -1.0, 0.6)
    moved = detect(moved_copy(walker, tmp_path / "moved", pose), tmp_path / "moved.jsonl")
    assert moved.code == 0
    c, s = math.cos(pose.yaw), math.sin(pose.yaw)
    want = []
    for line in walker_run.lines:
        tracks = []
        for t in line["tracks"]:
            (x, y), (vx, vy) = t["position"], t["velocity"]
            position = [pose.x + c * x - s * y, pose.y + s * x + c * y]
            tracks.append(
                {**t, "position": position, "velocity": [c * vx - s * vy, s * vx + c * vy]}
            )
        want.append({**line, "tracks": tracks})
    assert_same_lines(moved.lines, want)


# -- bad input -------------------------------------------------------------------------------


def small_copy(small_recording: Path, out: Path) -> Path:
    shutil.copytree(small_recording, out)
    return out


def test_a_frame_that_cannot_be_read_is_named_counted_and_written_with_an_error(
    small_recording: Path, tmp_path: Path
) -> None:
    rec = small_copy(small_recording, tmp_path / "rec")
    (rec / "depth" / "000002.png").write_bytes(b"\x89PNG\r\n\x1a\n broken")
    (rec / "depth" / "000005.png").unlink()
    result = detect(rec, tmp_path / "out.jsonl")
    assert result.code == 0, result.stderr
    frames = len(RecordingReader(rec))
    assert [line["frame"] for line in result.lines] == list(range(frames))
    bad = {line["frame"]: line for line in result.lines if "error" in line}
    assert bad.keys() == {2, 5}
    for k, line in bad.items():
        assert line.keys() == {"t", "frame", "error"}
        assert f"depth/{k:06d}.png" in line["error"]
    warnings = result.stderr.splitlines()
    assert len(warnings) == 2 and all(
        w.startswith("robotapp: warning: skipping frame") for w in warnings
    )
    assert "000002.png" in warnings[0] and "000005.png" in warnings[1]
    assert f"detect: {frames} frames (2 skipped) in " in result.stdout


def test_a_recording_none_of_whose_frames_can_be_read_exits_2(
    small_recording: Path, tmp_path: Path
) -> None:
    rec = small_copy(small_recording, tmp_path / "rec")
    for png in (rec / "depth").iterdir():
        png.write_bytes(b"not a png")
    result = detect(rec, tmp_path / "out.jsonl")
    assert result.code == 2
    assert result.stderr.splitlines()[-1] == (
        f"robotapp: recording error: {rec}: no frame of the recording could be read"
    )
    assert all("error" in line for line in result.lines)


def one_error_line(result: Run) -> str:
    assert result.code == 2
    assert result.lines == [] and result.stdout == ""
    (line,) = result.stderr.splitlines()
    return line


def test_a_missing_or_broken_recording_exits_2_naming_it(
    small_recording: Path, tmp_path: Path
) -> None:
    line = one_error_line(detect(tmp_path / "nowhere", tmp_path / "out.jsonl"))
    assert line.startswith("robotapp: recording error: ") and "nowhere" in line
    rec = small_copy(small_recording, tmp_path / "rec")
    (rec / "frames.jsonl").write_text('{"index": 0, "stamp": "soon"}\n{"index": 1}\n')
    line = one_error_line(detect(rec, tmp_path / "out.jsonl"))
    assert f"{rec / 'frames.jsonl'}:1: 'stamp'" in line
    assert not (tmp_path / "out.jsonl").exists()


def test_an_output_that_cannot_be_written_exits_2_naming_it(
    small_recording: Path, tmp_path: Path
) -> None:
    for out in (tmp_path / "no-such-folder" / "out.jsonl", tmp_path):
        line = one_error_line(detect(small_recording, out))
        assert line.startswith(f"robotapp: error: --out {out}: cannot write: ")


@pytest.mark.parametrize(
    ("words", "expected"),
    [
        (("--config", "no-such-config.toml"), "configuration file not found"),
        (("--set", "perception.score_threshold=7"), "score_threshold"),
        (("--set", "perception.colour=red"), "colour"),
        (("--model", "no-such-model.onnx"), "no-such-model.onnx"),
    ],
)
def test_a_bad_configuration_exits_2_naming_it(
    small_recording: Path, tmp_path: Path, words: tuple[str, ...], expected: str
) -> None:
    line = one_error_line(detect(small_recording, tmp_path / "out.jsonl", *words))
    assert line.startswith("robotapp: configuration error: ") and expected in line


def test_a_model_that_does_not_load_exits_2_naming_it(
    small_recording: Path, tmp_path: Path
) -> None:
    model = tmp_path / "broken.onnx"
    model.write_bytes(b"not a model")
    line = one_error_line(detect(small_recording, tmp_path / "out.jsonl", "--model", str(model)))
    assert line.startswith("robotapp: configuration error: ") and str(model) in line


def test_an_interrupted_run_leaves_complete_lines(
    small_recording: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from robotapp.runtime import build

    real = build.build_pipeline

    class Interrupted:
        def __init__(self, config: Any) -> None:
            self.pipeline = real(config)
            self.calls = 0

        def process(self, frame: Any) -> Any:
            self.calls += 1
            if self.calls == 4:
                raise KeyboardInterrupt
            return self.pipeline.process(frame)

    monkeypatch.setattr(build, "build_pipeline", Interrupted)
    out = tmp_path / "out.jsonl"
    result = detect(small_recording, out)
    assert result.code == 130
    assert out.read_text().endswith("\n")
    assert [line["frame"] for line in result.lines] == [0, 1, 2]
    assert "detect: 3 frames (0 skipped)" in result.stdout and "interrupted" in result.stdout


class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_a_terminal_gets_a_progress_bar(
    small_recording: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    terminal = Terminal()
    monkeypatch.setattr("sys.stderr", terminal)
    with contextlib.redirect_stdout(io.StringIO()):
        code = detect_cmd.run(parse(str(small_recording), "--out", str(tmp_path / "o.jsonl")))
    assert code == 0
    frames = len(RecordingReader(small_recording))
    assert f"\rdetect small [{'#' * 30}] {frames}/{frames} frames" in terminal.getvalue()


def test_the_command_module_loads_no_tool_when_imported() -> None:
    import subprocess
    import sys

    code = (
        "import sys, robotapp.cli.detect; "
        "print([m for m in sys.modules if m.startswith('robotapp.tools') or m == 'torch'])"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


# -- a recording of the app's own run ----------------------------------------------------------


def simulate_records() -> bool:
    """Whether ``robotapp simulate`` has ``--record DIR`` (the recorder, issue 18)."""
    with contextlib.redirect_stdout(io.StringIO()) as text, contextlib.suppress(SystemExit):
        parse("--help", command=simulate)
    return "--record" in text.getvalue()


@contextlib.contextmanager
def live_detections() -> Iterator[list[tuple[Any, list[dict[str, Any]]]]]:
    """What the live run's perception computed: (frame, detections as detect writes them)
    for each frame ``ProposalPipeline.process`` took."""
    from robotapp.perception.pipeline import ProposalPipeline
    from robotapp.tools.detect import detection_json

    seen: list[tuple[Any, list[dict[str, Any]]]] = []
    real = ProposalPipeline.process

    def process(self: ProposalPipeline, frame: Any) -> Any:
        estimate = real(self, frame)
        seen.append((frame, [detection_json(d, frame.odom) for d in estimate.detections]))
        return estimate

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(ProposalPipeline, "process", process)
        yield seen


def match_frames(
    live: list[tuple[Any, list[dict[str, Any]]]], lines: list[dict[str, Any]]
) -> list[tuple[list[dict[str, Any]], dict[str, Any]]]:
    """Each live frame with the recorded line of the same instant: the recording's stamps
    are the live frames' ``stamp`` or ``source_stamp``, maybe less the first one's."""
    stamps = np.array([line["t"] for line in lines])
    best: list[tuple[list[dict[str, Any]], dict[str, Any]]] = []
    for attribute in ("stamp", "source_stamp"):
        times = [getattr(frame, attribute) for frame, _ in live]
        if any(t is None for t in times):
            continue
        for offset in {0.0, float(times[0] - stamps[0])}:
            pairs = []
            for t, (_, detections) in zip(times, live, strict=True):
                k = int(np.argmin(np.abs(stamps - (t - offset))))
                if abs(stamps[k] - (t - offset)) < 1e-3:
                    pairs.append((detections, lines[k]))
            best = max(best, pairs, key=len)
    return best


@pytest.mark.skipif(
    not simulate_records(),
    reason="robotapp simulate has no --record DIR yet (the app's recorder, issue 18, is not "
    "in this tree)",
)
def test_a_recording_of_a_simulated_run_replays_with_the_detections_the_run_saw(
    walker: Path, tmp_path: Path
) -> None:
    scenario = tmp_path / "walker.toml"
    scenario.write_text(
        SCENARIO.read_text().replace("duration_s = 18.0", f"duration_s = {SECONDS}")
    )
    record = tmp_path / "record"
    with live_detections() as live, contextlib.redirect_stdout(io.StringIO()):
        args = parse(str(scenario), "--record", str(record), "--quiet", command=simulate)
        assert simulate.run(args) == 0
    (recording,) = record.iterdir()  # the run's subfolder, named by its start time
    result = detect(recording, tmp_path / "replayed.jsonl", "--config", "sim")
    assert result.code == 0, result.stderr
    pairs = match_frames(live, result.lines)
    assert len(live) >= 50 and len(pairs) >= 0.95 * len(live)
    # the recording keeps millimetres: a detection may move by the rounding, and one scored
    # at the threshold may go either way
    same = 0
    for detections, line in pairs:
        mine = sorted(line["detections"], key=lambda d: d["position"])
        theirs = sorted(detections, key=lambda d: d["position"])
        same += [d["class"] for d in mine] == [d["class"] for d in theirs] and all(
            close(a["box"], b["box"], 3.0) and close(a["position"], b["position"], 0.05)
            for a, b in zip(mine, theirs, strict=True)
        )
    assert same >= 0.95 * len(pairs)
    assert sum(bool(d) for d, _ in pairs) >= 40  # the walker was seen
