"""Evaluation and benchmark reports: Markdown tables beside the paper's figures, plus PNGs.

``write_report(result, out_dir)`` writes ``report.md`` and ``ap_per_class.png``,
``framework.png``, ``map_by_distance.png``, ``confusion.png``, ``pr_curves.png``.
``write_bench_report(bench, out_dir)`` writes ``bench.md`` and ``runtime.png``.

The result dict holds rates as fractions 0..1; the tables print them as percentages
like the paper. Missing values (None, NaN, absent keys, a missing tracker) print as
"n/a" and are drawn as absent. The framework table has the tracker's rows (+KF: track
boxes with the last detection's class and score; +KF+HMM: the HMM's class and
probability) and the gain of +KF+HMM over the raw detections beside the paper's; the
CLEAR MOT table names the tracking parameters (``params.tracking``) and says why MOT
is missing when it is (no tracker, or data without world ground truth).

Plots use ``matplotlib.figure.Figure`` directly (the Agg canvas, no pyplot and no
global state), so reports can be written from any thread or a headless service.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from robotapp.common.classes import PERSON_CLASSES
from robotapp.tools.evaluation import paper

NA = "n/a"
UNTRAINED_WARNING = "untrained model: numbers are not meaningful"
CONFUSION_CLASSES: tuple[str, ...] = ("background", *PERSON_CLASSES)

REPORT_NAME = "report.md"
BENCH_NAME = "bench.md"
FIGURES: tuple[str, ...] = (
    "ap_per_class.png",
    "framework.png",
    "map_by_distance.png",
    "confusion.png",
    "pr_curves.png",
)
BENCH_FIGURE = "runtime.png"

_OURS_COLOR = "tab:blue"
_PAPER_COLOR = "tab:orange"
_DPI = 110


# ---------------------------------------------------------------------------- values


def _num(value: Any) -> float | None:
    """A finite float, or None for None / NaN / inf / non-numbers (bools included)."""
    if value is None or isinstance(value, bool):
        return None
    try:
        x = float(value)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None


def _get(mapping: Any, *keys: str) -> Any:
    """``mapping[k1][k2]...`` or None where any level is missing or not a mapping."""
    node = mapping
    for key in keys:
        if not isinstance(node, Mapping):
            return None
        node = node.get(key)
    return node


def _pct(value: Any) -> str:
    x = _num(value)
    return NA if x is None else f"{100.0 * x:.2f}"


def _count(value: Any) -> str:
    x = _num(value)
    return NA if x is None else f"{round(x):d}"


def _fixed(value: Any, digits: int = 1, unit: str = "") -> str:
    x = _num(value)
    return NA if x is None else f"{x:.{digits}f}{unit}"


def _cell(text: Any) -> str:
    """Text safe inside a Markdown table cell."""
    return str(text).replace("|", "\\|").replace("\n", " ")


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    lines = ["| " + " | ".join(_cell(h) for h in header) + " |"]
    lines.append("|" + "|".join("---" for _ in header) + "|")
    lines.extend("| " + " | ".join(_cell(c) for c in row) + " |" for row in rows)
    return lines


# --------------------------------------------------------------------------- figures


def _figure(width: float = 7.0, height: float = 4.2):
    from matplotlib.figure import Figure  # lazy: importing the module needs no matplotlib

    return Figure(figsize=(width, height), dpi=_DPI, layout="constrained")


def _save(fig, path: Path) -> None:
    fig.savefig(path, dpi=_DPI, format="png", bbox_inches="tight", pad_inches=0.15)


def _bar_pairs(ax, labels: Sequence[str], ours: Sequence[float | None], theirs, title: str):
    """Grouped bars, ours vs paper, in percent; a missing value is drawn as an absent bar
    with an "n/a" mark at its foot."""
    width = 0.38
    xs = list(range(len(labels)))
    for offset, values, color, name in (
        (-width / 2, ours, _OURS_COLOR, "ours"),
        (width / 2, theirs, _PAPER_COLOR, "paper"),
    ):
        heights = [100.0 * v if v is not None else 0.0 for v in values]
        bars = ax.bar([x + offset for x in xs], heights, width, color=color, label=name)
        for bar, v in zip(bars, values, strict=True):
            cx = bar.get_x() + bar.get_width() / 2
            if v is None:
                ax.text(cx, 1.0, NA, ha="center", va="bottom", fontsize=8, rotation=90)
            else:
                ax.text(cx, bar.get_height() + 1.0, f"{100 * v:.1f}", ha="center", fontsize=7)
    ax.set_xticks(xs, labels)
    ax.set_ylim(0, 105)
    ax.set_ylabel("%")
    ax.set_title(title)
    ax.grid(axis="y", alpha=0.3)
    ax.legend(loc="upper right", fontsize=8)


def _plot_ap(result: Mapping, path: Path, source: str) -> None:
    fig = _figure(8.0, 4.5)
    ax = fig.add_subplot()
    labels = [*PERSON_CLASSES, "MAP"]
    ours = [_num(_get(result, "detector", "ap", c)) for c in PERSON_CLASSES]
    ours.append(_num(_get(result, "detector", "map")))
    theirs = [paper.DETECTOR_AP[c] for c in PERSON_CLASSES] + [paper.DETECTOR_MAP]
    _bar_pairs(ax, labels, ours, theirs, "Detector AP @ IoU 0.5 per class")
    ax.tick_params(axis="x", labelsize=8)
    fig.supxlabel(f"ours: {source} | paper: Test set 1", fontsize=8)
    _save(fig, path)


def _plot_framework(result: Mapping, path: Path, source: str) -> None:
    fig = _figure(9.0, 4.2)
    labels = [paper.FRAMEWORK_LABELS[s] for s in paper.FRAMEWORK_STAGES]
    missing = [
        paper.FRAMEWORK_LABELS[s]
        for s in paper.FRAMEWORK_STAGES
        if not isinstance(_get(result, "framework", s), Mapping)
    ]
    for i, (metric, theirs, title) in enumerate(
        (("map", paper.FRAMEWORK_MAP, "MAP"), ("recall", paper.FRAMEWORK_RECALL, "recall"))
    ):
        ax = fig.add_subplot(1, 2, i + 1)
        ours = [_num(_get(result, "framework", s, metric)) for s in paper.FRAMEWORK_STAGES]
        _bar_pairs(ax, labels, ours, [theirs[s] for s in paper.FRAMEWORK_STAGES], title)
    note = f"ours: {source} | paper: Test set 2"
    if missing:
        note += f" | not available: {', '.join(missing)}"
    fig.suptitle("Framework evaluation: raw detections, +KF, +KF+HMM")
    fig.supxlabel(note, fontsize=8)
    _save(fig, path)


def _plot_distance(result: Mapping, path: Path, source: str) -> None:
    fig = _figure(7.0, 4.2)
    ax = fig.add_subplot()
    keys = paper.DISTANCE_KEYS
    xs = list(range(len(keys)))
    ours = [_num(_get(result, "by_distance", k)) for k in keys]
    theirs = [paper.MAP_BY_DISTANCE[k] for k in keys]
    ax.plot(xs, [100 * v for v in theirs], "s--", color=_PAPER_COLOR, label="paper")
    # NaN breaks the line where ours is missing; the point is marked n/a instead.
    ax.plot(
        xs,
        [100 * v if v is not None else math.nan for v in ours],
        "o-",
        color=_OURS_COLOR,
        label="ours",
    )
    for x, v in zip(xs, ours, strict=True):
        if v is None:
            ax.annotate(NA, (x, 2.0), ha="center", fontsize=8, color=_OURS_COLOR)
        else:
            ax.annotate(f"{100 * v:.1f}", (x, 100 * v + 2.0), ha="center", fontsize=7)
    ax.set_xticks(xs, [paper.DISTANCE_LABELS[k] for k in keys])
    ax.set_ylim(0, 100)
    ax.set_ylabel("MAP %")
    ax.set_xlabel(f"maximum distance (ours: {source} | paper: Test set 2)", fontsize=8)
    ax.set_title("Framework MAP by distance")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    _save(fig, path)


def _confusion_matrix(result: Mapping) -> tuple[list[str], list[list[float]]] | None:
    classes = _get(result, "confusion", "classes") or list(CONFUSION_CLASSES)
    matrix = _get(result, "confusion", "matrix")
    if not isinstance(matrix, Sequence) or not matrix:
        return None
    rows = [[_num(v) or 0.0 for v in row] for row in matrix]
    n = len(classes)
    if len(rows) != n or any(len(r) != n for r in rows):
        return None
    return [str(c) for c in classes], rows


def _plot_confusion(result: Mapping, path: Path, source: str) -> None:
    fig = _figure(7.0, 6.0)
    ax = fig.add_subplot()
    found = _confusion_matrix(result)
    if found is None:
        ax.text(0.5, 0.5, "confusion matrix not available", ha="center", va="center")
        ax.set_axis_off()
        ax.set_title("Confusion (rows: true, columns: detected)")
        _save(fig, path)
        return
    classes, rows = found
    normed = []
    for row in rows:
        total = sum(row)
        normed.append([v / total if total > 0 else 0.0 for v in row])
    image = ax.imshow(normed, cmap="Blues", vmin=0.0, vmax=1.0)
    fig.colorbar(image, ax=ax, fraction=0.046, label="fraction of the true class")
    for i, row in enumerate(rows):
        for j, count in enumerate(row):
            frac = normed[i][j]
            color = "white" if frac > 0.6 else "black"
            text = f"{round(count):d}\n{100 * frac:.0f}%"
            ax.text(j, i, text, ha="center", va="center", fontsize=8, color=color)
    ticks = list(range(len(classes)))
    ax.set_xticks(ticks, classes, rotation=35, ha="right", fontsize=8)
    ax.set_yticks(ticks, classes, fontsize=8)
    ax.set_xlabel("detected")
    ax.set_ylabel("true")
    ax.set_title(f"Confusion, rows normalised ({source})", fontsize=9)
    _save(fig, path)


def _plot_pr(result: Mapping, path: Path, source: str) -> None:
    fig = _figure(7.0, 5.0)
    ax = fig.add_subplot()
    drawn = 0
    for cls in PERSON_CLASSES:
        curve = _get(result, "detector", "curves", cls)
        precision = _get(curve, "precision") or []
        recall = _get(curve, "recall") or []
        pairs = [
            (r, p)
            for r, p in zip((_num(v) for v in recall), (_num(v) for v in precision), strict=False)
            if r is not None and p is not None
        ]
        ap = _pct(_get(result, "detector", "ap", cls))
        if not pairs:
            ax.plot([], [], label=f"{cls} (no curve, AP {ap})")
            continue
        ax.plot([r for r, _ in pairs], [p for _, p in pairs], label=f"{cls} (AP {ap})")
        drawn += 1
    if drawn == 0:
        ax.text(0.5, 0.5, "precision-recall curves not available", ha="center", va="center")
    ax.set_xlim(0, 1.0)
    ax.set_ylim(0, 1.02)
    ax.set_xlabel("recall")
    ax.set_ylabel("precision")
    ax.set_title(f"Detector precision-recall per class ({source})", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower left", fontsize=8)
    _save(fig, path)


# ---------------------------------------------------------------------------- report


def _source(result: Mapping) -> str:
    return str(result.get("data") or "unknown data")


def _code(text: Any) -> str:
    """Inline code, so names like ``config/*.toml`` are not read as emphasis."""
    return "`" + str(text).replace("`", "'") + "`"


def _src(result: Mapping) -> str:
    return _code(_source(result))


def _header(result: Mapping) -> list[str]:
    data = _source(result)
    model = str(result.get("model") or "unknown model")
    trained = result.get("model_trained")
    lines = ["# Evaluation report", ""]
    if trained is not True:
        lines += [
            f"> **WARNING: {UNTRAINED_WARNING}.** The detector's weights are not trained"
            " (or it is unknown whether they are); every figure below only exercises the"
            " pipeline.",
            "",
        ]
    lines += [
        f"- **Data:** {_code(data)}",
        f"- **Model:** {_code(model)} ({'trained' if trained is True else 'UNTRAINED'})",
        f"- **Frames:** {_count(result.get('frames'))}; **people:** {_count(result.get('people'))}",
        "- **Paper:** Vasquez et al., ECMR 2017, on its own hospital dataset"
        f" (MobilityAids; {paper.DETECTOR_GPU} GPU). Rates are percentages; {NA} = not available.",
        "",
    ]
    lines[-1:-1] = [f"- **Tracking parameters:** {_tracking_params(result)}"]
    params = result.get("params")
    if isinstance(params, Mapping) and params:
        lines += ["<details><summary>Parameters</summary>", "", "```json"]
        lines.append(json.dumps(params, indent=2, sort_keys=True, default=str))
        lines += ["```", "", "</details>", ""]
    return lines


def _tracking_params(result: Mapping) -> str:
    """Which tracking parameters the result used: the file, or the generic defaults."""
    tracking = _get(result, "params", "tracking")
    if not isinstance(tracking, Mapping):
        return f"{NA} (no tracker)"
    name = tracking.get("params_file")
    source = tracking.get("params_source")
    text = _code(name) if name else "the tracker's generic defaults"
    return text + (f" ({_cell(source)})" if source and name else "")


def _gain(ours: Any, base: Any) -> str:
    """``ours - base`` in percentage points, signed, or n/a."""
    a, b = _num(ours), _num(base)
    return NA if a is None or b is None else f"{100.0 * (a - b):+.2f}"


def _detector_section(result: Mapping) -> list[str]:
    header = ["", *PERSON_CLASSES, "MAP"]
    ours = [f"ours ({_source(result)})"]
    ours += [_pct(_get(result, "detector", "ap", c)) for c in PERSON_CLASSES]
    ours.append(_pct(_get(result, "detector", "map")))
    theirs = ["paper, proposals (Test set 1)"]
    theirs += [_pct(paper.DETECTOR_AP[c]) for c in PERSON_CLASSES]
    theirs.append(_pct(paper.DETECTOR_MAP))
    dsw = ["paper, dense sliding window (Test set 1)", *([NA] * len(PERSON_CLASSES))]
    dsw.append(_pct(paper.DSW_MAP))
    return [
        "## Detector: AP per class @ IoU 0.5 (as the paper's Table I)",
        "",
        f"**Source:** ours: {_src(result)}; paper: MobilityAids Test set 1.",
        "",
        *_table(header, [ours, theirs, dsw]),
        "",
        "![AP per class, ours vs paper](ap_per_class.png)",
        "",
        "![Precision-recall curves](pr_curves.png)",
        "",
    ]


def _framework_section(result: Mapping) -> list[str]:
    rows = []
    for stage in paper.FRAMEWORK_STAGES:
        ours = _get(result, "framework", stage)
        available = isinstance(ours, Mapping)
        label = paper.FRAMEWORK_LABELS[stage] + ("" if available else " (not available)")
        rows.append(
            [
                label,
                _pct(_get(ours, "map")),
                _pct(paper.FRAMEWORK_MAP[stage]),
                _pct(_get(ours, "recall")),
                _pct(paper.FRAMEWORK_RECALL[stage]),
            ]
        )
    raw, best = _get(result, "framework", "raw"), _get(result, "framework", "kf_hmm")
    rows.append(
        [
            "+KF+HMM - raw (points)",
            _gain(_get(best, "map"), _get(raw, "map")),
            _gain(paper.FRAMEWORK_MAP["kf_hmm"], paper.FRAMEWORK_MAP["raw"]),
            _gain(_get(best, "recall"), _get(raw, "recall")),
            _gain(paper.FRAMEWORK_RECALL["kf_hmm"], paper.FRAMEWORK_RECALL["raw"]),
        ]
    )
    header = ["stage", "MAP ours", "MAP paper", "recall ours", "recall paper"]
    return [
        "## Framework: raw detections, +KF, +KF+HMM",
        "",
        f"**Source:** ours: {_src(result)}; paper: MobilityAids Test set 2. Ground truth and"
        " hypotheses paired per frame by IoU (Hungarian); outside the field of view not counted.",
        "",
        "raw = the detections; +KF = the tracks' expected boxes with the class and score of"
        " each track's last detection; +KF+HMM = the same boxes with the HMM's most likely"
        f" class and its probability. Tracking parameters: {_tracking_params(result)}.",
        "",
        *_table(header, rows),
        "",
        "![Framework MAP and recall](framework.png)",
        "",
    ]


def _distance_section(result: Mapping) -> list[str]:
    keys = paper.DISTANCE_KEYS
    header = ["MAP", *(paper.DISTANCE_LABELS[k] for k in keys)]
    ours = [f"ours ({_source(result)})"] + [_pct(_get(result, "by_distance", k)) for k in keys]
    theirs = ["paper (Test set 2)"] + [_pct(paper.MAP_BY_DISTANCE[k]) for k in keys]
    return [
        "## Framework MAP by distance",
        "",
        f'**Source:** ours: {_src(result)} ("all" = within 10 m); paper: MobilityAids Test set 2.',
        "",
        *_table(header, [ours, theirs]),
        "",
        "![MAP by distance](map_by_distance.png)",
        "",
    ]


def _mot_section(result: Mapping) -> list[str]:
    mot = result.get("mot")
    lines = [
        "## Tracking: CLEAR MOT",
        "",
        f"**Source:** ours: {_src(result)}; paper: its own dataset.",
        "",
    ]
    if not isinstance(mot, Mapping):
        if isinstance(_get(result, "params", "tracking"), Mapping):
            why = (
                "No world ground truth (MobilityAids data has none): no CLEAR MOT figures"
                " (all n/a)."
            )
        else:
            why = "Tracker not available: no CLEAR MOT figures (all n/a)."
        lines += [why, ""]
        mot = {}
    else:
        radius = _fixed(mot.get("radius_m", 0.5), 2, " m")
        lines += [
            "Ground truth = the people in the field of view at their true floor position;"
            " hypotheses = the tracks in the field of view; matched within"
            f" {radius} on the floor. Tracking parameters: {_tracking_params(result)}.",
            "",
        ]
    motp = mot.get("motp", mot.get("motp_m"))
    rows = [
        ["MOTA (%)", _pct(mot.get("mota")), _pct(paper.MOTA)],
        ["MOTP (m, position error)", _fixed(motp, 3, " m"), NA],
        ["MOTP (paper's own %, not comparable)", NA, f"{paper.MOTP_PERCENT:.2f} %"],
        ["ID switches", _count(mot.get("id_switches")), NA],
        ["false positives", _count(mot.get("false_positives")), NA],
        ["misses", _count(mot.get("misses")), NA],
        ["matches", _count(mot.get("matches")), NA],
        ["ground truth (person-frames)", _count(mot.get("n_gt")), NA],
    ]
    lines += [
        *_table(["metric", "ours", "paper"], rows),
        "",
        f"> **MOTP caveat:** {paper.MOTP_CAVEAT}",
        "",
    ]
    return lines


def _confusion_section(result: Mapping) -> list[str]:
    lines = [
        "## Confusion (rows: true class, columns: detected)",
        "",
        f"**Source:** ours: {_src(result)}.",
        "",
    ]
    found = _confusion_matrix(result)
    if found is None:
        lines += ["Confusion matrix not available.", ""]
    else:
        classes, rows = found
        body = [[c, *(_count(v) for v in row)] for c, row in zip(classes, rows, strict=True)]
        lines += [*_table(["true \\ detected", *classes], body), ""]
    lines += ["![Confusion matrix](confusion.png)", ""]
    return lines


def write_report(result: dict, out_dir: Path) -> Path:
    """Write ``report.md`` and the five PNGs into ``out_dir`` (created); return the
    path of ``report.md``. ``result`` is the evaluation dict (module docstring)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    source = _source(result)
    _plot_ap(result, out_dir / "ap_per_class.png", source)
    _plot_framework(result, out_dir / "framework.png", source)
    _plot_distance(result, out_dir / "map_by_distance.png", source)
    _plot_confusion(result, out_dir / "confusion.png", source)
    _plot_pr(result, out_dir / "pr_curves.png", source)
    lines = [
        *_header(result),
        *_detector_section(result),
        *_framework_section(result),
        *_distance_section(result),
        *_mot_section(result),
        *_confusion_section(result),
    ]
    path = out_dir / REPORT_NAME
    path.write_text("\n".join(lines).rstrip() + "\n", encoding="utf-8")
    return path


# ----------------------------------------------------------------------------- bench


def _plot_runtime(bench: Mapping, path: Path) -> None:
    fig = _figure(11.0, 4.2)
    width = 0.38
    labels = ["proposals", "DSW"]
    xs = [0, 1]
    panels = (
        (
            "detector time per frame (ms)",
            [_num(_get(bench, "detector_ms", k, "median")) for k in ("proposals", "dsw")],
            [paper.DETECTOR_MS["proposals"], paper.DETECTOR_MS["dsw"]],
            f"paper ({paper.DETECTOR_GPU} GPU)",
            False,
        ),
        (
            "ROIs per frame (log)",
            [_num(_get(bench, "rois_per_frame", k)) for k in ("proposals", "dsw")],
            [float(paper.ROIS_PER_FRAME["proposals"]), float(paper.ROIS_PER_FRAME["dsw"])],
            "paper",
            True,
        ),
    )
    for i, (title, ours, theirs, paper_label, log) in enumerate(panels):
        ax = fig.add_subplot(1, 3, i + 1)
        for offset, values, color, name in (
            (-width / 2, ours, _OURS_COLOR, "ours (CPU)"),
            (width / 2, theirs, _PAPER_COLOR, paper_label),
        ):
            floor = 1.0 if log else 0.0
            heights = [v if v is not None and v > 0 else floor for v in values]
            bars = ax.bar([x + offset for x in xs], heights, width, color=color, label=name)
            for bar, v in zip(bars, values, strict=True):
                cx = bar.get_x() + bar.get_width() / 2
                text = NA if v is None else f"{v:,.0f}" if v >= 100 else f"{v:.1f}"
                ax.text(cx, bar.get_height(), text, ha="center", va="bottom", fontsize=7)
        if log:
            ax.set_yscale("log")
        ax.set_xticks(xs, labels)
        ax.set_title(title, fontsize=9)
        ax.grid(axis="y", alpha=0.3)
        ax.legend(fontsize=7, loc="upper left")
    ax = fig.add_subplot(1, 3, 3)
    stages = _get(bench, "stages_ms")
    items = [(str(k), _num(v)) for k, v in stages.items()] if isinstance(stages, Mapping) else []
    items = [(k, v) for k, v in items if v is not None]
    if items:
        ax.barh([k for k, _ in items], [v for _, v in items], color=_OURS_COLOR)
        ax.invert_yaxis()
        ax.tick_params(axis="y", labelsize=7)
        for y, (_, v) in enumerate(items):
            ax.text(v, y, f" {v:.1f}", va="center", fontsize=7)
    else:
        ax.text(0.5, 0.5, "stage times not available", ha="center", va="center")
        ax.set_axis_off()
    ax.set_title("perception stages, ours (ms per frame)", fontsize=9)
    ax.set_xlabel("ms")
    fig.suptitle(
        f"Runtime: ours on {bench.get('machine') or 'unknown machine'} (CPU) vs the paper "
        f"({paper.DETECTOR_GPU} GPU)",
        fontsize=10,
    )
    _save(fig, path)


def write_bench_report(bench: dict, out_dir: Path) -> Path:
    """Write ``bench.md`` and ``runtime.png`` into ``out_dir`` (created) for
    ``robotapp bench --report DIR``; return the path of ``bench.md``."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    _plot_runtime(bench, out_dir / BENCH_FIGURE)
    machine = bench.get("machine") or "unknown machine"
    lines = ["# Runtime benchmark", ""]
    if bench.get("model_trained") is not True:
        lines += [
            f"> **Note: {UNTRAINED_WARNING}** for detection; the timings are of the same"
            " network graph and remain valid, but the number of proposals may differ from a"
            " trained model's.",
            "",
        ]
    lines += [
        f"- **Machine:** {_code(machine)}; **threads:** {_count(bench.get('threads'))}",
        f"- **Paper:** {paper.DETECTOR_GPU} GPU; ours ran on this machine's CPU, so absolute"
        " times are not comparable, only the ratio of proposals to dense sliding window (DSW).",
        "",
        "## Detector: region proposals vs dense sliding window",
        "",
    ]
    speedup = _num(bench.get("dsw_speedup"))
    rows = [
        [
            "detector time per frame, proposals (median)",
            _fixed(_get(bench, "detector_ms", "proposals", "median"), 1, " ms"),
            f"{paper.DETECTOR_MS['proposals']:.0f} ms",
        ],
        [
            "detector time per frame, DSW (median)",
            _fixed(_get(bench, "detector_ms", "dsw", "median"), 1, " ms"),
            f"{paper.DETECTOR_MS['dsw']:.0f} ms",
        ],
        [
            "speed-up of proposals over DSW",
            NA if speedup is None else f"{speedup:.1f}x",
            f"{paper.DSW_SPEEDUP:.1f}x",
        ],
        [
            "ROIs per frame, proposals",
            _count(_get(bench, "rois_per_frame", "proposals")),
            f"~{paper.ROIS_PER_FRAME['proposals']:,}",
        ],
        [
            "ROIs per frame, DSW",
            _count(_get(bench, "rois_per_frame", "dsw")),
            f"~{paper.ROIS_PER_FRAME['dsw']:,}",
        ],
        [
            "proposal generation (median / p95)",
            f"{_fixed(_get(bench, 'proposals_ms', 'median'), 1, ' ms')} / "
            f"{_fixed(_get(bench, 'proposals_ms', 'p95'), 1, ' ms')}",
            NA,
        ],
        [
            "whole perception per frame (median / p95)",
            f"{_fixed(_get(bench, 'perception_ms', 'median'), 1, ' ms')} / "
            f"{_fixed(_get(bench, 'perception_ms', 'p95'), 1, ' ms')}",
            f"~{1000.0 / paper.ROBOT_LAPTOP_FPS:.0f} ms (~{paper.ROBOT_LAPTOP_FPS:.0f} frames/s,"
            " robot laptop)",
        ],
    ]
    lines += [
        f"**Source:** ours: {_code(machine)} (CPU); paper: {paper.DETECTOR_GPU} GPU.",
        "",
        *_table(["", "ours", "paper"], rows),
        "",
    ]
    stages = bench.get("stages_ms")
    lines += ["## Perception stages (ours, ms per frame)", ""]
    if isinstance(stages, Mapping) and stages:
        lines += [*_table(["stage", "ms"], [[k, _fixed(v, 2)] for k, v in stages.items()]), ""]
    else:
        lines += ["Stage times not available.", ""]
    lines += ["![Runtime, ours vs paper](runtime.png)", ""]
    path = out_dir / BENCH_NAME
    path.write_text("\n".join(lines).rstrip() + "\n", encoding="utf-8")
    return path
