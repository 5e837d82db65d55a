"""The recording format: writer/reader round trip, error reports, PNG checks, the sample."""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from robotapp.common.types import CameraMount, Intrinsics, Pose2D, depth_problem
from robotapp.drivers.playback import depth_png
from robotapp.drivers.playback import recording as rec
from robotapp.drivers.playback.recording import RecordingError, RecordingReader, RecordingWriter
from robotapp.world import sample

SMALL = Intrinsics(width=8, height=6, fx=6.0, fy=6.0, cx=3.5, cy=2.5)
MOUNT = CameraMount(x=0.1, y=-0.05, z=1.2, roll=0.0, pitch=0.2, yaw=0.01)


def _depth_mm(seed: int, intr: Intrinsics = SMALL) -> np.ndarray:
    rng = np.random.default_rng(seed)
    mm = rng.integers(0, 65536, size=(intr.height, intr.width)).astype(np.uint16)
    mm[0, 0] = 0
    return mm


def _write(path: Path, frames: int = 3, intr: Intrinsics = SMALL) -> list[np.ndarray]:
    written = []
    with RecordingWriter(path, intr, MOUNT, fps=10.0, source="test") as writer:
        for k in range(frames):
            mm = _depth_mm(k, intr)
            written.append(mm)
            writer.write(mm.astype(np.float64) / 1000.0, stamp=0.1 * k, odom=Pose2D(k, -k, 0.5))
    return written


# -- round trip -------------------------------------------------------------------------------


def test_round_trip_preserves_depth_stamps_odom_and_truth(tmp_path: Path) -> None:
    path = tmp_path / "rec"
    truths = [{"people": [{"id": 1, "world": [1.5, -0.25]}], "note": "ä"}, None, [1, 2, "x"]]
    depths = [_depth_mm(k) for k in range(3)]
    stamps = [0.0, 0.0666, 0.1333]
    with RecordingWriter(path, SMALL, MOUNT, fps=15.0, source="unit test") as writer:
        for k in range(3):
            entry = writer.write(
                depths[k] / 1000.0, stamps[k], Pose2D(0.5 * k, -1.0, 0.1 * k), truths[k]
            )
            assert entry.index == k
        assert writer.frame_count == 3

    reader = RecordingReader(path)
    assert reader.meta == rec.RecordingMeta(
        fps=15.0, intrinsics=SMALL, mount=MOUNT, source="unit test", frame_count=3
    )
    assert len(reader) == 3
    for k, entry in enumerate(reader):
        assert entry.index == k
        assert entry.stamp == stamps[k]
        assert entry.odom == Pose2D(0.5 * k, -1.0, 0.1 * k)
        assert entry.truth == truths[k]
        assert entry.depth_file == path / f"depth/{k:06d}.png"
        depth = reader.load_depth(entry)
        assert depth.dtype == np.float32
        assert depth.shape == (SMALL.height, SMALL.width)
        np.testing.assert_array_equal(np.rint(depth.astype(np.float64) * 1000), depths[k])
    lines = (path / "frames.jsonl").read_text().splitlines()
    assert "truth" not in json.loads(lines[1])


def test_exact_millimetres_decode_to_the_nearest_float32() -> None:
    mm = np.arange(65536, dtype=np.uint16)
    metres = rec.decode_depth(mm)
    np.testing.assert_array_equal(metres, (mm / 1000.0).astype(np.float32))
    np.testing.assert_array_equal(rec.encode_depth_mm(metres), mm)


_float_depths = hnp.arrays(
    dtype=st.sampled_from([np.float32, np.float64]),
    shape=st.tuples(st.integers(1, 5), st.integers(1, 6)),
    elements=st.one_of(
        st.floats(allow_nan=True, allow_infinity=True, width=32),
        st.floats(min_value=0.0, max_value=70.0, width=32),
        st.sampled_from(
            [float(np.float32(v)) for v in (0.0005, 0.0004999, 65.535, 65.5354, 65.5356, 1e9)]
        ),
    ),
)


@settings(max_examples=60, deadline=None)
@given(depth=_float_depths)
def test_any_float_depth_reads_back_rounded_to_mm_or_zero(depth: np.ndarray) -> None:
    h, w = depth.shape
    intr = Intrinsics(width=w, height=h, fx=5.0, fy=5.0, cx=w / 2, cy=h / 2)
    with tempfile.TemporaryDirectory() as tmp:
        with RecordingWriter(Path(tmp) / "r", intr, CameraMount(), fps=30.0) as writer:
            writer.write(depth, stamp=0.0)
        reader = RecordingReader(Path(tmp) / "r")
        back = reader.load_depth(reader[0])
    with np.errstate(invalid="ignore", over="ignore"):
        mm = np.rint(depth.astype(np.float64) * 1000)
        valid = np.isfinite(mm) & (mm > 0) & (mm <= 65535)
    expected = np.where(valid, mm, 0) / 1000
    np.testing.assert_array_equal(back, expected.astype(np.float32))
    assert not np.isnan(back).any()


def test_an_unclosed_writer_leaves_a_readable_recording(tmp_path: Path) -> None:
    path = tmp_path / "rec"
    writer = RecordingWriter(path, SMALL, MOUNT, fps=10.0)
    for k in range(2):
        writer.write(_depth_mm(k) / 1000.0, stamp=k * 0.1)
    # no close(): as if the process died here, halfway through the next line
    with (path / "frames.jsonl").open("a") as f:
        f.write('{"index": 2, "stamp": 0.2, "dep')
    reader = RecordingReader(path)
    assert reader.meta.frame_count == 0
    assert len(reader) == 2
    assert reader.dropped_partial_line
    np.testing.assert_array_equal(np.rint(reader.load_depth(reader[1]) * 1000), _depth_mm(1))
    writer.close()


def test_writer_rejects_bad_arguments_and_existing_recordings(tmp_path: Path) -> None:
    path = tmp_path / "rec"
    with RecordingWriter(path, SMALL, MOUNT, fps=10.0) as writer:
        with pytest.raises(ValueError, match="shape"):
            writer.write(np.zeros((3, 3)), stamp=0.0)
        writer.write(np.ones((6, 8)), stamp=1.0)
        with pytest.raises(ValueError, match="stamp"):
            writer.write(np.ones((6, 8)), stamp=0.5)
        with pytest.raises(ValueError):
            writer.write(np.ones((6, 8)), stamp=2.0, truth={"x": float("nan")})
    with pytest.raises(ValueError, match="closed"):
        writer.write(np.ones((6, 8)), stamp=3.0)
    assert len(RecordingReader(path)) == 1
    with pytest.raises(RecordingError, match="already holds a recording"):
        RecordingWriter(path, SMALL, MOUNT, fps=10.0)


# -- errors at open time ----------------------------------------------------------------------


def test_missing_folder_and_missing_recording_json(tmp_path: Path) -> None:
    with pytest.raises(RecordingError, match="does not exist"):
        RecordingReader(tmp_path / "nowhere")
    (tmp_path / "empty").mkdir()
    with pytest.raises(RecordingError, match=r"recording\.json: missing"):
        RecordingReader(tmp_path / "empty")


def test_malformed_recording_json_names_file_and_line(tmp_path: Path) -> None:
    path = tmp_path / "rec"
    _write(path, frames=1)
    meta = path / "recording.json"
    meta.write_text('{\n  "format": "robotapp-recording",\n  "version": 1,,\n}\n')
    with pytest.raises(RecordingError) as info:
        RecordingReader(path)
    assert f"{meta}:3:" in str(info.value)
    assert info.value.path == meta
    assert info.value.line == 3


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"format": "something-else"}, "'format'"),
        ({"version": 2}, "reads version 1"),
        ({"fps": 0}, "'fps'"),
        ({"intrinsics": {"width": 8}}, "'intrinsics.height'"),
        ({"mount": {"x": 0, "y": 0, "z": "high", "roll": 0, "pitch": 0, "yaw": 0}}, "'mount.z'"),
        ({"depth_scale_m": -1}, "'depth_scale_m'"),
    ],
)
def test_bad_values_in_recording_json_name_the_key(
    tmp_path: Path, change: dict[str, object], message: str
) -> None:
    path = tmp_path / "rec"
    _write(path, frames=1)
    meta = path / "recording.json"
    obj = json.loads(meta.read_text())
    obj.update(change)
    meta.write_text(json.dumps(obj))
    with pytest.raises(RecordingError, match=message) as info:
        RecordingReader(path)
    assert str(meta) in str(info.value)


@pytest.mark.parametrize(
    ("line", "message"),
    [
        ('{"index": 1, "stamp": 0.1, ', "not valid JSON"),
        ('{"index": 1, "stamp": 0.1, "depth": "depth/000001.png", "odom": [0, 0]}', "'odom'"),
        ('{"index": 7, "stamp": 0.1, "depth": "depth/000001.png", "odom": [0, 0, 0]}', "'index'"),
        ('{"index": 1, "stamp": -5, "depth": "depth/000001.png", "odom": [0, 0, 0]}', "earlier"),
        ('{"index": 1, "stamp": 0.1, "depth": "../x.png", "odom": [0, 0, 0]}', "inside"),
        ("[1, 2, 3]", "expected a JSON object"),
    ],
)
def test_a_bad_frames_line_fails_at_open_naming_the_line(
    tmp_path: Path, line: str, message: str
) -> None:
    path = tmp_path / "rec"
    _write(path, frames=3)
    frames = path / "frames.jsonl"
    lines = frames.read_text().splitlines()
    lines[1] = line
    frames.write_text("\n".join(lines) + "\n")
    with pytest.raises(RecordingError, match=message) as info:
        RecordingReader(path)
    assert f"{frames}:2:" in str(info.value)
    assert info.value.line == 2


def test_missing_frames_jsonl(tmp_path: Path) -> None:
    path = tmp_path / "rec"
    _write(path, frames=1)
    (path / "frames.jsonl").unlink()
    with pytest.raises(RecordingError, match=r"frames\.jsonl: missing"):
        RecordingReader(path)


# -- broken PNGs ------------------------------------------------------------------------------


@pytest.fixture
def big_recording(tmp_path: Path) -> RecordingReader:
    """A 200x120 noisy frame: big enough that a cut-off file still holds whole rows."""
    intr = Intrinsics(width=200, height=120, fx=100.0, fy=100.0, cx=99.5, cy=59.5)
    path = tmp_path / "big"
    with RecordingWriter(path, intr, CameraMount(), fps=10.0) as writer:
        rng = np.random.default_rng(3)
        for k in range(2):
            writer.write(rng.uniform(0.5, 8.0, (120, 200)), stamp=k * 0.1)
    return RecordingReader(path)


def _corrupt(data: bytes, how: str) -> bytes:
    if how == "empty":
        return b""
    if how == "garbage":
        return b"this is not a png at all " * 40
    if how == "header then garbage":
        return data[:8] + b"\x13\x37garbage" * 100
    if how == "cut in half":
        return data[: len(data) // 2]
    if how == "cut before IEND":
        return data[:-12]
    if how == "bytes flipped":
        mid = len(data) // 2
        return data[:mid] + bytes(b ^ 0xFF for b in data[mid : mid + 64]) + data[mid + 64 :]
    raise AssertionError(how)


@pytest.mark.parametrize(
    "how",
    ["empty", "garbage", "header then garbage", "cut in half", "cut before IEND", "bytes flipped"],
)
def test_truncated_or_corrupt_png_is_unreadable_and_silent(
    big_recording: RecordingReader, how: str, capfd: pytest.CaptureFixture[str]
) -> None:
    entry = big_recording[1]
    entry.depth_file.write_bytes(_corrupt(entry.depth_file.read_bytes(), how))
    with pytest.raises(RecordingError) as info:
        big_recording.load_depth(entry)
    assert info.value.reason == rec.UNREADABLE_PNG
    assert str(entry.depth_file) in str(info.value)
    assert "unreadable PNG" in str(info.value)
    # the other frame still loads, and open3d printed nothing
    assert big_recording.load_depth(big_recording[0]).shape == (120, 200)
    out, err = capfd.readouterr()
    assert "Open3D" not in out + err


def test_wrong_size_wrong_format_and_missing_png(tmp_path: Path) -> None:
    path = tmp_path / "rec"
    _write(path, frames=4)
    reader = RecordingReader(path)
    o3d = depth_png._open3d()
    o3d.io.write_image(str(reader[0].depth_file), o3d.geometry.Image(np.ones((5, 8), np.uint16)))
    o3d.io.write_image(str(reader[1].depth_file), o3d.geometry.Image(np.ones((6, 8), np.uint8)))
    o3d.io.write_image(str(reader[2].depth_file), o3d.geometry.Image(np.ones((6, 8, 3), np.uint16)))
    reader[3].depth_file.unlink()
    cases = [
        (rec.WRONG_SIZE, "8x5"),
        (rec.WRONG_FORMAT, "8-bit greyscale"),
        (rec.WRONG_FORMAT, "16-bit RGB"),
        (rec.MISSING_FILE, "no such file"),
    ]
    for entry, (reason, text) in zip(reader, cases, strict=True):
        with pytest.raises(RecordingError, match=text) as info:
            reader.load_depth(entry)
        assert info.value.reason == reason
        assert info.value.path == entry.depth_file


# -- the built-in sample ----------------------------------------------------------------------


@pytest.fixture(scope="module")
def sample_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return sample.ensure_sample_recording(tmp_path_factory.mktemp("cache-a"))


def _tree_bytes(root: Path) -> dict[str, bytes]:
    return {
        str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()
    }


def test_sample_is_generated_once_and_deterministic(sample_dir: Path, tmp_path: Path) -> None:
    assert sample_dir.name == f"sample-recording-{sample.SAMPLE_VERSION}"
    assert sample.ensure_sample_recording(sample_dir.parent) == sample_dir  # cached
    # a cache holding the old sample (v1, the numpy cylinder) gets the new one beside it
    old = tmp_path / "cache-b" / "sample-recording-v1"
    _write(old, frames=2)
    again = sample.ensure_sample_recording(tmp_path / "cache-b")
    assert again != old and sample.SAMPLE_VERSION != "v1"
    assert _tree_bytes(again) == _tree_bytes(sample_dir)
    assert len(RecordingReader(old)) == 2  # left alone
    assert not [p for p in (tmp_path / "cache-b").iterdir() if p.name.endswith(".tmp")]


def test_sample_frames_show_the_walker_and_the_pedestrian(sample_dir: Path) -> None:
    """The simulated world's corridor: a walker user comes up to the robot, a pedestrian
    walks into the view and away; the world's ground truth in every frame."""
    from robotapp.tools.datasets.recording_dataset import RecordingDataset, truth_from_json

    reader = RecordingReader(sample_dir)
    meta = reader.meta
    assert meta.intrinsics == Intrinsics.kinect2_qhd()
    assert meta.mount == CameraMount(z=1.0, pitch=0.0)
    assert meta.fps == 15.0 and sample.SAMPLE_VERSION in meta.source
    assert len(reader) == meta.frame_count == sample.SAMPLE_FRAMES == 90
    walker_x, pedestrian_seen = [], []
    for entry in reader:
        depth = reader.load_depth(entry)
        assert depth_problem(depth, meta.intrinsics) is None
        assert entry.odom == Pose2D()
        assert not depth[:, :100].any() and not depth[:, -100:].any()  # no depth at the edges
        valid = depth[depth > 0]
        assert valid.min() >= 0.5 and valid.max() <= 8.0
        robot, people = truth_from_json(entry.truth)
        assert robot == Pose2D() and [(p.id, p.cls) for p in people] == [
            (1, "walker"),
            (2, "pedestrian"),
        ]
        for person in people:
            if person.visible_box is None or person.visible_fraction < 0.9:
                continue
            x0, y0, x1, y1 = person.visible_box
            if x0 <= 100 or x1 >= 859:
                continue  # cut by an edge band: the box holds the background too
            seen = depth[y0 : y1 + 1, x0 : x1 + 1]
            seen = seen[seen > 0]
            # much of the box is the person, at the body's depth (the rest: the background)
            assert np.mean(np.abs(seen - person.camera[2]) < 0.3) > 0.3
            if person.cls == "walker":  # its frame, ahead of the body
                assert person.camera[2] - 0.6 < np.percentile(seen, 5) < person.camera[2] - 0.2
        walker, pedestrian = people
        assert walker.in_fov and walker.visible_fraction == 1.0
        walker_x.append(walker.world[0])
        pedestrian_seen.append(pedestrian.visible_box is not None)
    assert walker_x[0] == 6.0 and 2.0 < walker_x[-1] < 2.5
    assert np.all(np.diff(walker_x) < 0)  # coming up all the time
    assert not pedestrian_seen[0] and all(pedestrian_seen[20:])  # walks into the view
    assert len(RecordingDataset(sample_dir)) == 90  # the datasets' reader takes it


def test_default_cache_dir_order(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    for name in ("ROBOTAPP_CACHE", "CACHE_DIRECTORY", "XDG_CACHE_HOME"):
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert sample.default_cache_dir() == tmp_path / "home" / ".cache" / "robotapp"
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert sample.default_cache_dir() == tmp_path / "xdg" / "robotapp"
    monkeypatch.setenv("CACHE_DIRECTORY", str(tmp_path / "systemd"))
    assert sample.default_cache_dir() == tmp_path / "systemd"
    monkeypatch.setenv("ROBOTAPP_CACHE", str(tmp_path / "mine"))
    assert sample.default_cache_dir() == tmp_path / "mine"


def test_sample_generation_race_and_interruption(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    target = tmp_path / f"sample-recording-{sample.SAMPLE_VERSION}"

    def competitor_wins(path: Path) -> None:
        _write(path, frames=1)
        _write(target, frames=2)  # another process renames its copy into place first

    monkeypatch.setattr(sample, "write_sample_recording", competitor_wins)
    assert sample.ensure_sample_recording(tmp_path) == target
    assert len(RecordingReader(target)) == 2
    assert [p.name for p in tmp_path.iterdir()] == [target.name]

    def interrupted(path: Path) -> None:
        _write(path, frames=1)
        raise KeyboardInterrupt

    monkeypatch.setattr(sample, "write_sample_recording", interrupted)
    other = tmp_path / "other"
    with pytest.raises(KeyboardInterrupt):
        sample.ensure_sample_recording(other)
    assert list(other.iterdir()) == []  # no half recording left behind
