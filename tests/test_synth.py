"""``robotapp synth`` and ``robotapp dataset synth``: files, determinism, errors."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import pytest

from robotapp.tools.datasets.dataset_synth import synth_dataset
from robotapp.tools.datasets.mobilityaids import MobilityAidsReader
from robotapp.tools.datasets.recording_dataset import RecordingDataset
from tests.helpers import SMALL_SENSOR, run_robotapp

ROOT = Path(__file__).resolve().parents[1]

SMALL = """
name = "small_walker"
duration_s = 1.0
fps = 10.0
seed = 4

{sensor}
[[walls]]
from = [-1.0, 2.5]
to = [10.0, 2.5]

[[people]]
class = "walker"
path = [[5.0, 0.5], [3.0, 0.0]]
speed_mps = 0.8

[[people]]
class = "wheelchair"
path = [[4.0, -1.0], [4.0, -1.0]]
speed_mps = 0.0
""".replace("{sensor}", SMALL_SENSOR)


def digest(folder: Path) -> dict[str, str]:
    return {
        str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file() and p.name != "dataset.json"
    }


@pytest.fixture()
def small_scenario(tmp_path: Path) -> Path:
    path = tmp_path / "small.toml"
    path.write_text(SMALL)
    return path


def test_synth_writes_a_recording_with_ground_truth(tmp_path: Path, small_scenario: Path) -> None:
    out = tmp_path / "rec"
    result = run_robotapp("synth", str(small_scenario), "-o", str(out))
    assert result.returncode == 0, result.stderr
    assert "10 frames" in result.stdout
    dataset = RecordingDataset(out)
    assert len(dataset) == 10
    classes = {a.cls for frame in dataset for a in frame.annotations}
    assert classes == {"walker", "wheelchair"}
    first = dataset[0]
    depth = first.load_depth()
    assert depth.shape == (108, 192) and depth.max() > 0


def test_same_scenario_and_seed_give_identical_png_bytes(
    tmp_path: Path, small_scenario: Path
) -> None:
    for name in ("a", "b"):
        assert (
            run_robotapp("synth", str(small_scenario), "-o", str(tmp_path / name)).returncode == 0
        )
    a, b = digest(tmp_path / "a" / "depth"), digest(tmp_path / "b" / "depth")
    assert a == b and len(a) == 10
    other = small_scenario.read_text().replace("seed = 4", "seed = 5")
    small_scenario.write_text(other)
    assert run_robotapp("synth", str(small_scenario), "-o", str(tmp_path / "c")).returncode == 0
    assert digest(tmp_path / "c" / "depth") != a


def test_synth_mobilityaids_layout_reads_back(tmp_path: Path, small_scenario: Path) -> None:
    out = tmp_path / "ma"
    result = run_robotapp("synth", str(small_scenario), "-o", str(out), "--format", "mobilityaids")
    assert result.returncode == 0, result.stderr
    first_line = next((out / "Annotations_DepthJet").glob("*.yml")).read_text().splitlines()[0]
    assert first_line == "%YAML:1.0"
    reader = MobilityAidsReader(out, image_set="small_walker")
    assert len(reader) == 10
    assert {a.cls for f in reader for a in f.annotations} == {"walker", "wheelchair"}


BAD = {
    "unknown class": ('class = "walker"', 'class = "skater"', "class"),
    "one-point path with speed": ("path = [[5.0, 0.5], [3.0, 0.0]]", "path = [[5.0, 0.5]]", "path"),
    "negative duration": ("duration_s = 1.0", "duration_s = -1.0", "duration_s"),
    "unknown key": ("seed = 4", "seed = 4\ncolour = 3", "colour"),
    "unknown then": ("speed_mps = 0.8", 'speed_mps = 0.8\nthen = "dance"', "then"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_scenarios_exit_2_naming_the_key(
    tmp_path: Path, small_scenario: Path, case: str
) -> None:
    old, new, key = BAD[case]
    small_scenario.write_text(small_scenario.read_text().replace(old, new, 1))
    result = run_robotapp("synth", str(small_scenario), "-o", str(tmp_path / "x"))
    assert result.returncode == 2, result.stdout + result.stderr
    assert key in result.stderr and str(small_scenario) in result.stderr
    assert not (tmp_path / "x").exists()


def test_dataset_synth_splits_and_is_the_same_with_workers(tmp_path: Path) -> None:
    one = synth_dataset(tmp_path / "one", 24, 3, workers=1, frames_per_scene=4, fmt="mobilityaids")
    two = synth_dataset(tmp_path / "two", 24, 3, workers=2, frames_per_scene=4, fmt="mobilityaids")
    assert one["splits"] == two["splits"]
    assert digest(tmp_path / "one") == digest(tmp_path / "two")
    splits = one["splits"]
    assert sum(s["frames"] for s in splits.values()) == 24
    manifest = json.loads((tmp_path / "one" / "dataset.json").read_text())
    assert manifest["scenes"] == 6
    assert manifest["generator"]["scene_revision"] >= 2  # written so a model card can cite it
    names = {
        split: (tmp_path / "one" / "ImageSets" / f"{split}.txt").read_text().split()
        for split in ("train", "val", "test")
    }
    assert sum(len(v) for v in names.values()) == 24
    train = MobilityAidsReader(tmp_path / "one", image_set="train")
    assert len(train) == len(names["train"])
    instances = sum(
        s["instances"].get(c, 0)
        for s in splits.values()
        for c in ("pedestrian", "wheelchair", "push_wheelchair", "crutches", "walker")
    )
    assert instances > 0


def test_dataset_synth_cli(tmp_path: Path) -> None:
    result = run_robotapp(
        "dataset",
        "synth",
        "--out",
        str(tmp_path / "d"),
        "--frames",
        "6",
        "--seed",
        "1",
        "--frames-per-scene",
        "3",
        "--format",
        "recording",
    )
    assert result.returncode == 0, result.stderr
    recordings = sorted((tmp_path / "d").glob("*/random_1_*"))
    assert len(recordings) == 2
    assert all(len(RecordingDataset(r)) == 3 for r in recordings)
    assert (
        run_robotapp("dataset", "synth", "--out", str(tmp_path / "e"), "--frames", "0").returncode
        == 2
    )
