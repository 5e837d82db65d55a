"""Dataset I/O: the MobilityAids layout (hand-written files, writer round trip, errors),
project recordings with synthetic ground truth, and the common DatasetReader view."""

from __future__ import annotations

import math
import tempfile
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robotapp.common.types import CameraMount, Intrinsics, Pose2D
from robotapp.drivers.playback.recording import RecordingWriter
from robotapp.tools.datasets.annotations import (
    Annotation,
    DatasetError,
    DatasetReader,
    LabelledFrame,
    from_mobilityaids_class,
    to_mobilityaids_class,
)
from robotapp.tools.datasets.mobilityaids import (
    MobilityAidsReader,
    MobilityAidsWriter,
    depth_jet_image,
    format_annotation_yaml,
    frame_name,
    jet_colormap,
    parse_opencv_yaml,
    read_annotation_file,
    stamp_from_name,
)
from robotapp.tools.datasets.recording_dataset import (
    RecordingDataset,
    truth_from_json,
    truth_to_json,
)
from robotapp.world.spec import PersonTruth

QHD = Intrinsics(width=960, height=540, fx=540.686, fy=540.686, cx=479.75, cy=269.75)
SMALL = Intrinsics(width=64, height=48, fx=50.0, fy=50.0, cx=31.5, cy=23.5)

FRAME_A = "seq_1468843761.9306272380"  # two objects, a list
FRAME_B = "seq_1468843762.0000000000"  # one object, a mapping
FRAME_C = "seq_1468843762.0666666666"  # depth '-1', walking_frame, wrapped flow mapping
FRAME_D = "seq_1468843762.1333333333"  # no annotation file

# Annotation files in the dataset's own form: %YAML:1.0, values as quoted strings.
ANNOTATION_A = """%YAML:1.0
annotation:
  filename: seq_1468843761.9306272380.png
  object:
  - bndbox: {depth: '2.914', xmax: '647', xmin: '534', ymax: '420', ymin: '67'}
    name: pedestrian
  - bndbox: {depth: '4.2', xmax: '300', xmin: '120', ymax: '500', ymin: '90'}
    name: wheelchair
  size: {height: '540', width: '960'}
"""
ANNOTATION_B = """%YAML:1.0
annotation:
  filename: seq_1468843762.0000000000.png
  object:
    bndbox:
      depth: '3.5'
      xmax: '700'
      xmin: '600'
      ymax: '530'
      ymin: '100'
    name: crutches
  size:
    height: '540'
    width: '960'
"""
ANNOTATION_C = """%YAML:1.0
# wrapped the way PyYAML wraps long flow mappings
annotation:
    filename: 'seq_1468843762.0666666666.png'
    object:
    -   bndbox: {depth: '-1', xmax: '958', xmin: '800', ymax: '539',
            ymin: '0'}
        name: walking_frame
    -   bndbox: {depth: '1.25', xmax: '420', xmin: '380', ymax: '330', ymin: '200'}
        name: push_wheelchair
    size: {height: '540', width: '960'}
"""
CALIBRATION = """# Kinect v2, registered qHD depth
fx = 540.686
fy=540.686
   cx   =   479.75
cy = 269.75   # optical centre
baseline = 0.07
"""
ODOMETRY_A = """%YAML:1.0
transform:
  translation: {x: '1.5', y: '-0.25', z: '0'}
  rotation: {x: '0', y: '0', z: '0.3826834323650898', w: '0.9238795325112867'}
"""


def _write_png16(path: Path, mm: np.ndarray) -> None:
    import open3d as o3d

    path.parent.mkdir(parents=True, exist_ok=True)
    assert o3d.io.write_image(str(path), o3d.geometry.Image(np.ascontiguousarray(mm)))


def _depth_mm(seed: int, intr: Intrinsics) -> np.ndarray:
    rng = np.random.default_rng(seed)
    mm = rng.integers(500, 8000, size=(intr.height, intr.width)).astype(np.uint16)
    mm[:, :3] = 0
    return mm


@pytest.fixture
def hand_written(tmp_path: Path) -> tuple[Path, dict[str, np.ndarray]]:
    root = tmp_path / "mobilityaids"
    depths = {}
    for k, name in enumerate((FRAME_A, FRAME_B, FRAME_C, FRAME_D)):
        depths[name] = _depth_mm(k, QHD)
        _write_png16(root / "Images_Depth" / f"{name}.png", depths[name])
    ann = root / "Annotations_DepthJet"
    ann.mkdir()
    (ann / f"{FRAME_A}.yml").write_text(ANNOTATION_A)
    (ann / f"{FRAME_B}.yml").write_text(ANNOTATION_B)
    (ann / f"{FRAME_C}.yml").write_text(ANNOTATION_C)
    (root / "camera_calibration.txt").write_text(CALIBRATION)
    (root / "odometry_TestSet2").mkdir()
    (root / "odometry_TestSet2" / f"{FRAME_A}.yml").write_text(ODOMETRY_A)
    (root / "ImageSets").mkdir()
    (root / "ImageSets" / "TestSet1.txt").write_text(f"{FRAME_C}\n{FRAME_A}\n\n{FRAME_D}\n")
    (root / "ImageSets" / "TrainSet_DepthJet.txt").write_text(f"{FRAME_B}\n")
    return root, depths


# -- (a) the dataset's own files ---------------------------------------------------------------


def test_reads_hand_written_dataset_files(hand_written: tuple[Path, dict]) -> None:
    root, depths = hand_written
    reader = MobilityAidsReader(root, "TestSet1")
    assert len(reader) == 3
    frames = {f.name: f for f in reader}
    assert list(frames) == [FRAME_C, FRAME_A, FRAME_D]  # the image set's order

    a = frames[FRAME_A]
    assert a.annotations == (
        Annotation("pedestrian", (534.0, 67.0, 647.0, 420.0), depth_m=2.914),
        Annotation("wheelchair", (120.0, 90.0, 300.0, 500.0), depth_m=4.2),
    )
    assert a.intrinsics == QHD
    assert a.stamp == pytest.approx(1468843761.930627238, abs=1e-6)
    assert a.odom is not None
    assert (a.odom.x, a.odom.y) == (1.5, -0.25)
    assert a.odom.yaw == pytest.approx(math.pi / 4, abs=1e-9)
    depth = a.load_depth()
    assert depth.dtype == np.float32 and depth.shape == (540, 960)
    np.testing.assert_array_equal(depth, depths[FRAME_A].astype(np.float32) / np.float32(1000))

    c = frames[FRAME_C]
    assert c.annotations == (
        Annotation("walker", (800.0, 0.0, 958.0, 539.0), depth_m=None),
        Annotation("push_wheelchair", (380.0, 200.0, 420.0, 330.0), depth_m=1.25),
    )
    assert c.odom is None  # no odometry file
    assert frames[FRAME_D].annotations == ()  # no annotation file: no objects

    (b,) = reader.frames("TrainSet_DepthJet")
    assert b.annotations == (Annotation("crutches", (600.0, 100.0, 700.0, 530.0), depth_m=3.5),)
    assert reader.split_names() == ("TestSet1", "TrainSet_DepthJet")


def test_without_an_image_set_every_depth_png_is_listed(hand_written: tuple[Path, dict]) -> None:
    root, _ = hand_written
    reader = MobilityAidsReader(root)
    assert [f.name for f in reader] == sorted([FRAME_A, FRAME_B, FRAME_C, FRAME_D])
    assert [f.name for f in reader.frames()] == [f.name for f in reader]


def test_class_names_map_walking_frame_to_walker() -> None:
    assert from_mobilityaids_class("walking_frame") == "walker"
    assert to_mobilityaids_class("walker") == "walking_frame"
    assert from_mobilityaids_class("person") == "pedestrian"  # the authors' tools' name
    for cls in ("pedestrian", "wheelchair", "push_wheelchair", "crutches"):
        assert from_mobilityaids_class(to_mobilityaids_class(cls)) == cls
    with pytest.raises(ValueError, match="bicycle"):
        from_mobilityaids_class("bicycle")


def test_yaml_subset_parses_block_flow_and_quoted_forms() -> None:
    text = """%YAML 1.0
---
a: plain text  # a comment
b: 'it''s'
c: "tab\\there \\u00e4"
d:
  - 1
  - [x, 'y', {k: v}]
  -
    e: ~
f: {}
g: []
h:
i: img[1].png
...
"""
    assert parse_opencv_yaml(text) == {
        "a": "plain text",
        "b": "it's",
        "c": "tab\there ä",
        "d": ["1", ["x", "y", {"k": "v"}], {"e": None}],
        "f": {},
        "g": [],
        "h": None,
        "i": "img[1].png",
    }


# -- (b) writer -> reader round trip -----------------------------------------------------------


def test_writer_reader_round_trip(tmp_path: Path) -> None:
    root = tmp_path / "out"
    stamps = [1500000000.0, 1500000000.0666667, 1500000000.1333334]
    frames = [
        [
            Annotation("walker", (3.0, 4.0, 30.0, 40.0), depth_m=2.5, track_id=7),
            Annotation("pedestrian", (10.5, 0.0, 20.25, 47.0), depth_m=None),
        ],
        [],
        [Annotation("push_wheelchair", (0.0, 1.0, 63.0, 47.0), depth_m=1.2345678901234)],
    ]
    odoms = [Pose2D(1.0, -2.0, 0.3), None, Pose2D(-0.5, 0.25, -3.0)]
    depths = [_depth_mm(k, SMALL).astype(np.float64) / 1000.0 for k in range(3)]
    names = [frame_name(s) for s in stamps]
    with MobilityAidsWriter(root, SMALL) as writer:
        for name, depth, anns, odom in zip(names, depths, frames, odoms, strict=True):
            writer.write(name, depth, anns, odom)
        writer.write_image_set("TestSet1", names[::-1])

    reader = MobilityAidsReader(root, "TestSet1")
    got = list(reader)
    assert [f.name for f in got] == names[::-1]
    for frame, anns, odom, depth, stamp in zip(
        got[::-1], frames, odoms, depths, stamps, strict=True
    ):
        assert frame.intrinsics == SMALL
        assert frame.stamp == stamp
        # track ids are not stored in the dataset's format
        assert frame.annotations == tuple(
            Annotation(a.cls, a.box, a.depth_m, None, None) for a in anns
        )
        if odom is None:
            assert frame.odom is None
        else:
            assert frame.odom is not None
            assert (frame.odom.x, frame.odom.y) == (odom.x, odom.y)
            assert frame.odom.yaw == pytest.approx(odom.yaw, abs=1e-12)
        np.testing.assert_allclose(frame.load_depth(), depth, atol=5e-4)


def test_writer_writes_depth_jet_and_calibration(tmp_path: Path) -> None:
    import open3d as o3d

    root = tmp_path / "out"
    depth = _depth_mm(3, SMALL)
    with MobilityAidsWriter(root, SMALL) as writer:
        writer.write("seq_1.0000000000", depth / 1000.0, [])
    jet = np.asarray(o3d.io.read_image(str(root / "Images_DepthJet" / "seq_1.0000000000.png")))
    assert jet.dtype == np.uint8 and jet.shape == (48, 64, 3)
    np.testing.assert_array_equal(jet, depth_jet_image(depth))
    assert (root / "camera_calibration.txt").read_text() == (
        "fx = 50\nfy = 50\ncx = 31.5\ncy = 23.5\n"
    )
    # the same calibration again is fine; another one is refused
    MobilityAidsWriter(root, SMALL).close()
    with pytest.raises(DatasetError, match=r"camera_calibration\.txt"):
        MobilityAidsWriter(root, Intrinsics(64, 48, 51.0, 50.0, 31.5, 23.5))


def test_writer_never_overwrites_a_frame(tmp_path: Path) -> None:
    with MobilityAidsWriter(tmp_path, SMALL, depth_jet=False) as writer:
        writer.write("seq_1.0000000000", np.ones((48, 64)), [])
        with pytest.raises(DatasetError, match="already exists"):
            writer.write("seq_1.0000000000", np.ones((48, 64)), [])
        with pytest.raises(ValueError, match="shape"):
            writer.write("seq_2.0000000000", np.ones((4, 6)), [])
        with pytest.raises(ValueError, match="frame name"):
            writer.write("../escape", np.ones((48, 64)), [])


boxes = st.tuples(st.floats(0, 2000, allow_nan=False), st.floats(0, 2000, allow_nan=False)).map(
    sorted
)
annotations = st.builds(
    lambda cls, xs, ys, depth: Annotation(cls, (xs[0], ys[0], xs[1], ys[1]), depth),
    st.sampled_from(["pedestrian", "wheelchair", "push_wheelchair", "crutches", "walker"]),
    boxes,
    boxes,
    st.none() | st.floats(0.001, 100.0),
)


@settings(max_examples=60, deadline=None)
@given(st.lists(annotations, max_size=4))
def test_annotation_yaml_round_trips_any_annotation(anns: list[Annotation]) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "x.yml"
        path.write_text(format_annotation_yaml("x", 960, 540, anns))
        assert read_annotation_file(path) == (tuple(anns), (960, 540))


def test_frame_names_carry_the_stamp() -> None:
    assert frame_name(1468843761.5) == "seq_1468843761.5000000000"
    for stamp in (0.0, 1.25, 1468843761.930627238, 1700000000.0666666):
        name = frame_name(stamp)
        assert len(name.split(".")[1]) == 10
        assert stamp_from_name(name) == stamp
    assert stamp_from_name("inoutdoor_0001") is None
    with pytest.raises(ValueError):
        frame_name(-1.0)


def test_jet_colormap_is_opencvs() -> None:
    lut = jet_colormap()
    assert lut.shape == (256, 3) and lut.dtype == np.uint8
    # entries of cv2.applyColorMap(COLORMAP_JET), in RGB order (OpenCV's rounding of .5 values)
    assert lut[0].tolist() == [0, 0, 128]
    assert lut[5].tolist() == [0, 0, 148]
    assert lut[35].tolist() == [0, 12, 255]
    assert lut[96].tolist() == [2, 255, 254]
    assert lut[128].tolist() == [130, 255, 126]
    assert lut[160].tolist() == [255, 252, 0]
    assert lut[255].tolist() == [128, 0, 0]
    mm = np.array([[0, 1000], [2000, 4000]], dtype=np.uint16)
    jet = depth_jet_image(mm)
    assert jet[0, 0].tolist() == lut[0].tolist() and jet[1, 1].tolist() == lut[255].tolist()
    assert (depth_jet_image(np.full((2, 2), 7, np.uint16)) == lut[0]).all()


# -- (c) the exact text the writer writes ------------------------------------------------------


def test_writer_annotation_text_is_the_datasets_form(tmp_path: Path) -> None:
    anns = [
        Annotation("pedestrian", (534, 67, 647, 420), depth_m=2.914),
        Annotation("walker", (10, 20, 30.5, 40), depth_m=None),
    ]
    with MobilityAidsWriter(tmp_path, QHD, depth_jet=False) as writer:
        writer.write(FRAME_A, np.zeros((540, 960)), anns, Pose2D(1.5, -0.25, 0.0))
    text = (tmp_path / "Annotations_DepthJet" / f"{FRAME_A}.yml").read_text()
    assert text.startswith("%YAML:1.0\n")
    assert text == (
        "%YAML:1.0\n"
        "annotation:\n"
        "  filename: 'seq_1468843761.9306272380.png'\n"
        "  object:\n"
        "  - bndbox: {depth: '2.914', xmax: '647', xmin: '534', ymax: '420', ymin: '67'}\n"
        "    name: 'pedestrian'\n"
        "  - bndbox: {depth: '-1', xmax: '30.5', xmin: '10', ymax: '40', ymin: '20'}\n"
        "    name: 'walking_frame'\n"
        "  size: {height: '540', width: '960'}\n"
    )
    odom = (tmp_path / "odometry_TestSet2" / f"{FRAME_A}.yml").read_text()
    assert odom == (
        "%YAML:1.0\n"
        "transform:\n"
        "  rotation: {w: 1.0, x: 0.0, y: 0.0, z: 0.0}\n"
        "  translation: {x: 1.5, y: -0.25, z: 0.0}\n"
    )
    with MobilityAidsWriter(tmp_path, QHD, depth_jet=False) as writer:
        writer.write(FRAME_B, np.zeros((540, 960)), [])
    empty = (tmp_path / "Annotations_DepthJet" / f"{FRAME_B}.yml").read_text()
    assert "  object: []\n" in empty


# -- (d) errors name the file and the key ------------------------------------------------------

_GOOD_OBJECT = "{depth: '2', xmax: '647', xmin: '534', ymax: '420', ymin: '67'}"


def _annotation_text(bndbox: str = _GOOD_OBJECT, name: str = "pedestrian") -> str:
    return (
        "%YAML:1.0\nannotation:\n  filename: x.png\n  object:\n"
        f"  - bndbox: {bndbox}\n    name: {name}\n  size: {{height: '540', width: '960'}}\n"
    )


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        (
            _annotation_text("{depth: '2', xmax: 'abc', xmin: '534', ymax: '420', ymin: '67'}"),
            r"annotation\.object\[0\]\.bndbox\.xmax: 'abc' is not a number",
        ),
        (
            _annotation_text("{depth: '2', xmax: '647', xmin: '534', ymax: '420'}"),
            r"annotation\.object\[0\]\.bndbox\.ymin: missing",
        ),
        (_annotation_text(name="bicycle"), r"annotation\.object\[0\]\.name: unknown class"),
        (
            _annotation_text("{depth: '2', xmax: '500', xmin: '534', ymax: '420', ymin: '67'}"),
            r"annotation\.object\[0\]\.bndbox: .*xmin > xmax",
        ),
        (
            _annotation_text("{depth: '-3', xmax: '647', xmin: '534', ymax: '420', ymin: '67'}"),
            r"annotation\.object\[0\]\.bndbox\.depth: '-3' is neither",
        ),
        (_annotation_text("'647'"), r"annotation\.object\[0\]\.bndbox: '647' is not a mapping"),
        ("%YAML:1.0\nannotations:\n  object: []\n", r"annotation: missing"),
        ("%YAML:1.0\nannotation:\n  size: {width: '960', height: 'x'}\n", r"size\.height"),
        (_annotation_text("{depth: '2', xmax: '647'"), r":6: not valid YAML"),
        ("%YAML:1.0\nannotation:\n\tobject: []\n", r":3: not valid YAML"),
        ("%YAML:1.0\nannotation:\n  filename: 'x.png\n", r":4: not valid YAML"),
        ("%YAML:1.0\na: 1\n---\nb: 2\n", r":3: not valid YAML"),
        ("%YAML:1.0\na: 1\n   b: 2\n", r":3: not valid YAML"),
    ],
)
def test_malformed_annotation_files_name_file_and_key(
    tmp_path: Path, text: str, expected: str
) -> None:
    path = tmp_path / f"{FRAME_A}.yml"
    path.write_text(text)
    with pytest.raises(DatasetError, match=expected) as info:
        read_annotation_file(path)
    assert str(info.value).startswith(str(path))
    assert info.value.path == path


def test_bad_calibration_odometry_and_size_name_file_and_key(
    hand_written: tuple[Path, dict],
) -> None:
    root, _ = hand_written
    calibration = root / "camera_calibration.txt"
    calibration.write_text("fx = 540\ncx = 479.75\ncy = 269.75\n")
    with pytest.raises(DatasetError, match=r"camera_calibration.txt: fy: missing"):
        MobilityAidsReader(root)
    calibration.write_text("fx = 540\nfy = wide\ncx = 479.75\ncy = 269.75\n")
    with pytest.raises(DatasetError, match=r"camera_calibration.txt:2: fy: 'wide'"):
        MobilityAidsReader(root)
    calibration.write_text(CALIBRATION)

    reader = MobilityAidsReader(root, "TestSet1")
    odometry = root / "odometry_TestSet2" / f"{FRAME_A}.yml"
    odometry.write_text("transform:\n  translation: {x: 1, y: 2, z: 0}\n  rotation: {x: 0}\n")
    with pytest.raises(DatasetError, match=r"odometry_TestSet2/.*\.yml: transform\.rotation\.y"):
        reader.frame(FRAME_A)

    (root / "Annotations_DepthJet" / f"{FRAME_B}.yml").write_text(
        ANNOTATION_B.replace("width: '960'", "width: '1920'")
    )
    with pytest.raises(DatasetError, match=r"annotation\.size: is 1920x540"):
        reader.frame(FRAME_B)
    with pytest.raises(DatasetError, match=r"ImageSets/NoSuchSet.txt: missing image set"):
        MobilityAidsReader(root, "NoSuchSet")
    with pytest.raises(DatasetError, match="missing annotation folder"):
        MobilityAidsReader(root, annotations="Annotations_RGB")


def test_broken_depth_png_is_a_dataset_error(hand_written: tuple[Path, dict]) -> None:
    root, _ = hand_written
    png = root / "Images_Depth" / f"{FRAME_D}.png"
    png.write_bytes(png.read_bytes()[:200])
    frame = MobilityAidsReader(root).frame(FRAME_D)
    with pytest.raises(DatasetError, match=rf"{FRAME_D}\.png: unreadable PNG"):
        frame.load_depth()


# -- (e) recordings with synthetic ground truth ------------------------------------------------


def _person(pid: int, cls: str, box: tuple | None, fraction: float, z: float) -> PersonTruth:
    return PersonTruth(
        id=pid,
        cls=cls,
        visible_box=box,
        amodal_box=None if box is None else (box[0], 0, box[2], 47),
        visible_fraction=fraction,
        world=(z, 0.5),
        camera=(-0.5, 1.0, z),
        in_fov=box is not None,
    )


def _write_truth_recording(path: Path) -> list[list[PersonTruth]]:
    people = [
        [
            _person(1, "pedestrian", (10, 5, 20, 40), 0.9, 3.0),
            _person(2, "walker", None, 0.0, 9.0),  # not visible: no annotation
            _person(3, "crutches", (40, 10, 44, 30), 0.2, 4.5),  # mostly occluded
        ],
        [],
        [_person(1, "wheelchair", (0, 0, 63, 47), 1.0, 1.5)],
    ]
    with RecordingWriter(path, SMALL, CameraMount(z=1.0), fps=15.0, source="tests") as writer:
        for k, frame in enumerate(people):
            robot = Pose2D(0.1 * k, 0.0, 0.05 * k)
            depth = np.full((48, 64), 2.0 + k, dtype=np.float32)
            writer.write(depth, stamp=k / 15.0, odom=robot, truth=truth_to_json(robot, frame))
    return people


def test_recording_dataset_gives_the_ground_truth_annotations(tmp_path: Path) -> None:
    people = _write_truth_recording(tmp_path / "rec")
    dataset = RecordingDataset(tmp_path / "rec")
    frames = list(dataset)
    assert len(dataset) == 3 and [f.name for f in frames] == ["000000", "000001", "000002"]
    assert frames[0].annotations == (
        Annotation("pedestrian", (10.0, 5.0, 20.0, 40.0), 3.0, track_id=1, visible_fraction=0.9),
        Annotation("crutches", (40.0, 10.0, 44.0, 30.0), 4.5, track_id=3, visible_fraction=0.2),
    )
    assert frames[1].annotations == ()
    assert frames[2].annotations == (Annotation("wheelchair", (0.0, 0.0, 63.0, 47.0), 1.5, 1, 1.0),)
    assert frames[2].intrinsics == SMALL
    assert frames[2].stamp == pytest.approx(2 / 15.0)
    assert frames[2].odom == Pose2D(0.2, 0.0, 0.1)
    assert (frames[2].load_depth() == np.float32(4.0)).all()
    robot, truth = dataset.truth(0)
    assert robot == Pose2D(0.0, 0.0, 0.0) and truth == people[0]

    strict = RecordingDataset(tmp_path / "rec", min_visible_fraction=0.5)
    assert [a.track_id for a in strict[0].annotations] == [1]
    assert dataset.split_names() == ()
    with pytest.raises(DatasetError):
        next(dataset.frames("TestSet1"))


def test_truth_json_round_trip_and_validation() -> None:
    people = [
        _person(4, "push_wheelchair", (1, 2, 3, 4), 0.5, 2.0),
        _person(5, "walker", None, 0.0, -1.0),
    ]
    robot = Pose2D(1.0, 2.0, -0.5)
    obj = truth_to_json(robot, people)
    assert obj["robot"] == [1.0, 2.0, -0.5]
    assert obj["people"][0] == {
        "id": 4,
        "class": "push_wheelchair",
        "visible_box": [1, 2, 3, 4],
        "amodal_box": [1, 0, 3, 47],
        "visible_fraction": 0.5,
        "world": [2.0, 0.5],
        "camera": [-0.5, 1.0, 2.0],
        "in_fov": True,
    }
    assert obj["people"][1]["visible_box"] is None
    assert truth_from_json(obj) == (robot, people)

    with pytest.raises(DatasetError, match=r"people\[0\]\.class: unknown class 'cat'"):
        truth_to_json(robot, [_person(1, "cat", None, 0.0, 1.0)])
    with pytest.raises(DatasetError, match=r"people\[1\]\.id: id 1 appears twice"):
        truth_to_json(robot, [_person(1, "walker", None, 0, 1), _person(1, "walker", None, 0, 1)])
    bad = {**obj, "people": [{**obj["people"][0], "visible_box": [1, 2, 3]}]}
    with pytest.raises(DatasetError, match=r"people\[0\]\.visible_box"):
        truth_from_json(bad)
    with pytest.raises(DatasetError, match=r"robot"):
        truth_from_json({"people": []})


def test_recording_without_ground_truth_is_an_error(tmp_path: Path) -> None:
    path = tmp_path / "rec"
    with RecordingWriter(path, SMALL, CameraMount(), fps=15.0) as writer:
        writer.write(np.ones((48, 64)), 0.0, truth={"people": [{"id": 1, "class": "pedestrian"}]})
    with pytest.raises(DatasetError, match=r"frames\.jsonl: truth\.robot: frame 0"):
        RecordingDataset(path)
    path2 = tmp_path / "rec2"
    with RecordingWriter(path2, SMALL, CameraMount(), fps=15.0) as writer:
        writer.write(np.ones((48, 64)), 0.0)
    with pytest.raises(DatasetError, match=r"frames\.jsonl: truth: frame 0 has no ground truth"):
        RecordingDataset(path2)


# -- (f) one interface for both ----------------------------------------------------------------


def _class_counts(reader: DatasetReader) -> tuple[int, Counter[str], list[tuple[int, int]]]:
    """Written against the protocol only: frames, class counts, depth shapes."""
    counts: Counter[str] = Counter()
    shapes = []
    for frame in reader:
        assert isinstance(frame, LabelledFrame)
        counts.update(a.cls for a in frame.annotations)
        shapes.append(frame.load_depth().shape)
    return len(reader), counts, shapes


def test_one_reader_interface_serves_both_sources(
    tmp_path: Path, hand_written: tuple[Path, dict]
) -> None:
    _write_truth_recording(tmp_path / "rec")
    recording = RecordingDataset(tmp_path / "rec")
    mobility = MobilityAidsReader(hand_written[0], "TestSet1")
    assert isinstance(recording, DatasetReader) and isinstance(mobility, DatasetReader)
    assert _class_counts(recording) == (
        3,
        Counter({"pedestrian": 1, "crutches": 1, "wheelchair": 1}),
        [(48, 64)] * 3,
    )
    assert _class_counts(mobility) == (
        3,
        Counter({"pedestrian": 1, "wheelchair": 1, "walker": 1, "push_wheelchair": 1}),
        [(540, 960)] * 3,
    )
