"""The evaluation and benchmark reports: Markdown tables beside the paper's figures, PNGs."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from robotapp.common.classes import PERSON_CLASSES
from robotapp.tools.evaluation import paper
from robotapp.tools.evaluation.report import (
    FIGURES,
    NA,
    UNTRAINED_WARNING,
    write_bench_report,
    write_report,
)

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _fake_result(trained: bool = True) -> dict:
    recall = [i / 10 for i in range(11)]
    curves = {
        c: {"precision": [1.0 - 0.05 * i for i in range(11)], "recall": recall}
        for c in PERSON_CLASSES
    }
    curves["walker"] = {"precision": [], "recall": []}
    matrix = [[0, 3, 1, 0, 0, 2]]
    matrix += [[2, 40, 1, 0, 3, 0], [1, 0, 30, 2, 0, 0], [0, 0, 4, 20, 0, 0]]
    matrix += [[3, 5, 0, 0, 18, 1], [0, 0, 0, 0, 0, 0]]  # walker never seen: an all-zero row
    return {
        "detector": {
            "map": 0.5123,
            "ap": {
                "pedestrian": 0.8111,
                "wheelchair": 0.7222,
                "push_wheelchair": 0.4333,
                "crutches": 0.6444,
                "walker": math.nan,
            },
            "curves": curves,
        },
        "mot": {
            "mota": 0.5555,
            "motp": 0.1234,
            "id_switches": 7,
            "false_positives": 42,
            "misses": None,
        },
        "framework": {
            "raw": {"map": 0.4111, "recall": 0.6222},
            "kf": {"map": 0.4333, "recall": 0.6444},
            "kf_hmm": None,
        },
        "by_distance": {
            "3": 0.6001,
            "4": 0.5902,
            "5": math.nan,
            "6": 0.5503,
            "7": None,
            "10": 0.5105,
        },
        "confusion": {
            "classes": ["background", *PERSON_CLASSES],
            "matrix": matrix,
        },
        "frames": 1200,
        "people": 37,
        "data": "synthetic world: config/scenarios/*.toml",
        "model": "models/detector.onnx",
        "model_trained": trained,
        "params": {"iou": 0.5, "max_distance_m": 10.0},
    }


def _fake_bench(trained: bool = False) -> dict:
    return {
        "proposals_ms": {"median": 3.21, "p95": 5.43},
        "rois_per_frame": {"proposals": 512, "dsw": 31234},
        "detector_ms": {"proposals": {"median": 61.7}, "dsw": {"median": 812.4}},
        "dsw_speedup": 13.17,
        "perception_ms": {"median": 88.8, "p95": 120.5},
        "stages_ms": {
            "ground": 4.2,
            "clusters": 2.1,
            "proposals": 3.2,
            "detector": 61.7,
            "tracker": 1.0,
        },
        "threads": 4,
        "machine": "test-box x86_64",
        "model_trained": trained,
    }


def _row(text: str, starts: str) -> str:
    rows = [line for line in text.splitlines() if line.startswith(starts)]
    assert len(rows) == 1, (starts, rows)
    return rows[0]


def _cells(row: str) -> list[str]:
    return [c.strip() for c in row.strip().strip("|").split("|")]


def _assert_png(path: Path) -> None:
    assert path.is_file(), path
    data = path.read_bytes()
    assert data.startswith(PNG_SIGNATURE), path
    assert len(data) > 5_000, (path, len(data))


@pytest.fixture(scope="module")
def report(tmp_path_factory) -> tuple[Path, str]:
    out = tmp_path_factory.mktemp("report") / "nested"
    path = write_report(_fake_result(), out)
    return path, path.read_text(encoding="utf-8")


def test_report_written_with_every_figure(report):
    path, text = report
    assert path.name == "report.md" and path.is_file()
    for name in FIGURES:
        _assert_png(path.parent / name)
        assert f"]({name})" in text  # embedded by a relative link


def test_header_names_data_and_model(report):
    _, text = report
    assert "synthetic world: config/scenarios/*.toml" in text
    assert "models/detector.onnx" in text
    assert "1200" in text and "37" in text
    assert UNTRAINED_WARNING not in text  # trained model: no warning


def _section(text: str, title: str) -> str:
    return text.split(title, 1)[1].split("\n## ", 1)[0]


def test_detector_table_like_table_one(report):
    _, text = report
    text = _section(text, "## Detector")
    ours = _cells(_row(text, "| ours ("))
    assert ours[1:] == ["81.11", "72.22", "43.33", "64.44", NA, "51.23"]
    theirs = _cells(_row(text, "| paper, proposals"))
    assert theirs[1:] == ["73.00", "89.60", "39.50", "66.90", "54.90", "64.98"]
    dsw = _cells(_row(text, "| paper, dense sliding window"))
    assert dsw[-1] == "63.67"


def test_framework_table(report):
    _, text = report
    assert _cells(_row(text, "| raw |")) == ["raw", "41.11", "47.37", "62.22", "64.77"]
    assert _cells(_row(text, "| +KF |")) == ["+KF", "43.33", "47.80", "64.44", "67.57"]
    assert _cells(_row(text, "| +KF+HMM (")) == [
        "+KF+HMM (not available)",
        NA,
        "51.98",
        NA,
        "73.33",
    ]


def test_distance_table(report):
    _, text = report
    section = _section(text, "## Framework MAP by distance")
    ours = _cells(_row(section, "| ours ("))
    assert ours[1:] == ["60.01", "59.02", NA, "55.03", NA, "51.05"]
    theirs = _cells(_row(section, "| paper (Test set 2)"))
    assert theirs[1:] == ["49.62", "53.55", "54.81", "52.03", "52.09", "51.98"]


def test_mot_table_and_caveat(report):
    _, text = report
    assert _cells(_row(text, "| MOTA")) == ["MOTA (%)", "55.55", "62.19"]
    assert _cells(_row(text, "| MOTP (m")) == ["MOTP (m, position error)", "0.123 m", NA]
    assert "70.60 %" in _row(text, "| MOTP (paper")
    assert _cells(_row(text, "| ID switches")) == ["ID switches", "7", NA]
    assert _cells(_row(text, "| false positives")) == ["false positives", "42", NA]
    assert _cells(_row(text, "| misses")) == ["misses", NA, NA]
    assert "not comparable" in text
    assert "nan" not in text.lower().replace("hungarian", "")


def test_tables_labelled_with_data_source(report):
    _, text = report
    assert text.count("**Source:** ours: `synthetic world: config/scenarios/*.toml`") >= 5


def test_untrained_model_and_missing_tracker(tmp_path):
    result = _fake_result(trained=False)
    result["mot"] = None
    result["framework"]["kf"] = None
    result["confusion"] = None
    result["detector"]["curves"] = {}
    text = write_report(result, tmp_path).read_text(encoding="utf-8")
    assert UNTRAINED_WARNING in text
    assert text.index(UNTRAINED_WARNING) < text.index("## Detector")  # in the header
    assert "Tracker not available" in text
    assert "**Tracking parameters:** n/a (no tracker)" in text
    assert _cells(_row(text, "| MOTA")) == ["MOTA (%)", NA, "62.19"]
    assert _cells(_row(text, "| +KF (not available)"))[1] == NA
    assert _cells(_row(text, "| +KF+HMM - raw"))[1:] == [NA, "+4.61", NA, "+8.56"]
    assert "Confusion matrix not available" in text
    for name in FIGURES:
        _assert_png(tmp_path / name)


def _tracked_result() -> dict:
    """A result with every tracker figure, as ``robotapp evaluate`` writes it now."""
    result = _fake_result()
    result["framework"]["kf_hmm"] = {"map": 0.4611, "recall": 0.7022}
    result["mot"] = {
        "mota": 0.8123,
        "motp": 0.1567,
        "motp_m": 0.1567,
        "id_switches": 3,
        "false_positives": 12,
        "misses": 80,
        "matches": 900,
        "n_gt": 980,
        "frames": 300,
        "radius_m": 0.5,
    }
    result["params"]["tracking"] = {
        "params_file": "config/params/synthetic.toml",
        "params_source": "robotapp estimate-params on synthetic data",
        "options": {"gate_chi2": 5.991},
    }
    return result


def test_tracker_rows_gain_and_mot_beside_the_paper(tmp_path):
    text = write_report(_tracked_result(), tmp_path).read_text(encoding="utf-8")
    framework = _section(text, "## Framework: raw")
    assert _cells(_row(framework, "| +KF+HMM |")) == ["+KF+HMM", "46.11", "51.98", "70.22", "73.33"]
    assert _cells(_row(framework, "| +KF+HMM - raw")) == [
        "+KF+HMM - raw (points)",
        "+5.00",
        "+4.61",
        "+8.00",
        "+8.56",
    ]
    assert "not available" not in framework
    mot = _section(text, "## Tracking: CLEAR MOT")
    assert _cells(_row(mot, "| MOTA")) == ["MOTA (%)", "81.23", "62.19"]
    assert _cells(_row(mot, "| MOTP (m")) == ["MOTP (m, position error)", "0.157 m", NA]
    assert _cells(_row(mot, "| ID switches")) == ["ID switches", "3", NA]
    assert _cells(_row(mot, "| misses")) == ["misses", "80", NA]
    assert _cells(_row(mot, "| matches")) == ["matches", "900", NA]
    assert _cells(_row(mot, "| ground truth")) == ["ground truth (person-frames)", "980", NA]
    assert "Tracker not available" not in text
    # which tracking parameters: in the header and beside the tracker's figures
    header = text.split("## Detector", 1)[0]
    assert "**Tracking parameters:** `config/params/synthetic.toml`" in header
    assert "`config/params/synthetic.toml`" in framework and "`config/params/synthetic.toml`" in mot
    for name in FIGURES:
        _assert_png(tmp_path / name)


def test_generic_tracking_parameters_and_no_world_truth(tmp_path):
    result = _tracked_result()
    result["mot"] = None  # MobilityAids data: tracks, but no world ground truth
    result["params"]["tracking"]["params_file"] = ""
    text = write_report(result, tmp_path).read_text(encoding="utf-8")
    assert "**Tracking parameters:** the tracker's generic defaults" in text
    mot = _section(text, "## Tracking: CLEAR MOT")
    assert "No world ground truth" in mot and "Tracker not available" not in mot
    assert _cells(_row(mot, "| MOTA")) == ["MOTA (%)", NA, "62.19"]
    assert _cells(_row(text, "| +KF+HMM |"))[1] == "46.11"


def test_bench_report(tmp_path):
    path = write_bench_report(_fake_bench(), tmp_path)
    assert path == tmp_path / "bench.md"
    text = path.read_text(encoding="utf-8")
    _assert_png(tmp_path / "runtime.png")
    assert "](runtime.png)" in text
    assert _cells(_row(text, "| detector time per frame, proposals"))[1:] == ["61.7 ms", "43 ms"]
    assert _cells(_row(text, "| detector time per frame, DSW"))[1:] == ["812.4 ms", "297 ms"]
    assert _cells(_row(text, "| ROIs per frame, proposals"))[1:] == ["512", "~450"]
    assert _cells(_row(text, "| ROIs per frame, DSW"))[1:] == ["31234", "~29,000"]
    assert _cells(_row(text, "| speed-up"))[1:] == ["13.2x", f"{paper.DSW_SPEEDUP:.1f}x"]
    assert "GPU" in text and "test-box x86_64" in text
    assert UNTRAINED_WARNING in text
    assert _cells(_row(text, "| detector |")) == ["detector", "61.70"]


def test_bench_report_with_missing_values(tmp_path):
    bench = _fake_bench(trained=True)
    bench["detector_ms"] = {"proposals": {"median": None}, "dsw": None}
    bench["dsw_speedup"] = math.nan
    bench["stages_ms"] = {}
    text = write_bench_report(bench, tmp_path).read_text(encoding="utf-8")
    _assert_png(tmp_path / "runtime.png")
    assert _cells(_row(text, "| detector time per frame, DSW"))[1:] == [NA, "297 ms"]
    assert _cells(_row(text, "| speed-up"))[1] == NA
    assert UNTRAINED_WARNING not in text


def test_paper_constants_are_fractions():
    assert pytest.approx(0.6498) == paper.DETECTOR_MAP
    assert paper.DETECTOR_AP["push_wheelchair"] == pytest.approx(0.395)
    assert pytest.approx(0.6219) == paper.MOTA
    assert paper.FRAMEWORK_RECALL["kf_hmm"] == pytest.approx(0.7333)
    assert paper.MAP_BY_DISTANCE["10"] == pytest.approx(0.5198)
    assert all(0 < v < 1 for v in paper.DETECTOR_AP.values())
