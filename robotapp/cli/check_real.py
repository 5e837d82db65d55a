"""``robotapp check-real DIR``: the shipped detector and the tracker on real depth frames
(five_people, urfd_fall01_cam0, nicr_kinect2_patches under DIR), frame by frame, and the
figures against the goals (robotapp/tools/realdata_check.py; docs/perception.md, "Real
depth check")."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from robotapp.cli.common import EXIT_OK, Subparsers, fail

NAME = "check-real"


def add_parser(subparsers: Subparsers) -> None:
    parser = subparsers.add_parser(
        NAME,
        help="run the detector and tracker on real depth frames and report against the goals",
        description="Import the real depth frames under DIR (five_people/depth_mm.png: one "
        "Kinect v1 frame with its known floor; urfd_fall01_cam0/NNN.png: Kinect v1 frames at "
        "15 frames/s, mount from the floor; nicr_kinect2_patches/: Kinect v2 person crops, "
        "each scored at its person box in a blank 512x424 frame), run the detector (and the "
        "tracker on the sequence) and print what is found, frame by frame (class, score, "
        "position in the base frame), then the summary against the goals "
        "(docs/perception.md). A missing set is skipped and named. Exit 2 when DIR holds "
        "none of them.",
    )
    parser.add_argument("folder", metavar="DIR", help="the folder holding the real frames")
    parser.add_argument("--json", metavar="OUT", help="also write the report as JSON here")
    parser.add_argument(
        "--model", metavar="FILE", help="ONNX detector (default: the shipped models/detector.onnx)"
    )
    parser.add_argument("--threads", type=int, default=2, help="onnxruntime threads (default 2)")


def run(args: argparse.Namespace) -> int:
    from robotapp.perception.pipeline import ProposalPipeline, ProposalPipelineConfig
    from robotapp.perception.tracking.tracker import TrackerConfig
    from robotapp.resources import SHIPPED_MODEL, SHIPPED_PARAMS
    from robotapp.tools.realdata_check import check_real, report_lines

    folder = Path(args.folder)
    if not folder.is_dir():
        return fail(f"{folder}: no such folder")
    model = Path(args.model) if args.model else SHIPPED_MODEL
    if not model.is_file():
        return fail(f"{model}: no such model")
    tracking = TrackerConfig(params=str(SHIPPED_PARAMS) if SHIPPED_PARAMS.is_file() else "")
    config = ProposalPipelineConfig(model=str(model), threads=args.threads)
    report = check_real(folder, ProposalPipeline(config, tracking=tracking))
    if not report.frames:
        return fail(f"{folder}: holds none of {', '.join(report.missing)}")
    print("\n".join(report_lines(report)))
    if args.json:
        Path(args.json).write_text(json.dumps(report.to_json(), indent=1) + "\n")
    return EXIT_OK
