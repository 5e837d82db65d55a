"""``robotapp detect RECORDING --out RESULTS.jsonl``: offline perception, the configured
``[perception]`` and ``[tracking]`` of ``run`` on every frame of a recording, one JSON line
per frame (robotapp/tools/detect.py; the format: docs/detect.md)."""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Callable
from pathlib import Path

from robotapp.cli.common import EXIT_OK, EXIT_USAGE, Subparsers, add_overrides, fail, load

NAME = "detect"

#: Exit status of a run interrupted with Ctrl-C (128 + SIGINT).
EXIT_INTERRUPTED = 130


def add_parser(subparsers: Subparsers) -> None:
    parser = subparsers.add_parser(
        NAME,
        help="run perception and the tracker offline on a recording, one JSON line per frame",
        description="Run the perception pipeline and the tracker of a configuration "
        "(its [perception] and [tracking], as robotapp run builds them) on every frame of a "
        "recording (docs/recording-format.md), in order, none dropped, and write one JSON "
        "line per frame as it goes: its stamp, index, detections (box, class, score, floor "
        "position in the base frame) and tracks (id, class, probability, position and "
        "velocity in the world frame) (docs/detect.md). A frame that cannot be read is "
        "named, counted and written as a line with 'error'. Prints a summary line at the "
        "end; a missing or broken recording, an unwritable output or a bad configuration "
        "exits 2.",
    )
    parser.add_argument("recording", metavar="RECORDING", help="a recording folder")
    parser.add_argument(
        "--out", required=True, metavar="RESULTS.jsonl", help="the results (JSON lines; replaced)"
    )
    parser.add_argument(
        "--config",
        default="dry-run",
        metavar="FILE",
        help="configuration file or built-in name whose [perception] and [tracking] are used "
        "(default: the built-in dry-run)",
    )
    parser.add_argument(
        "--model",
        default=None,
        metavar="FILE",
        help="ONNX detector (same as --set perception.model=FILE; default: [perception] model "
        "of the configuration)",
    )
    add_overrides(parser)


def run(args: argparse.Namespace) -> int:
    from robotapp.drivers.playback.recording import RecordingError, RecordingReader
    from robotapp.runtime.build import build_pipeline
    from robotapp.tools.detect import DetectStats, detect
    from robotapp.tools.progress import Progress

    overrides = list(args.overrides)
    if args.model is not None:
        overrides.append(f"perception.model={args.model}")
    config = load(args.config, overrides)
    if config is None:
        return EXIT_USAGE
    try:
        reader = RecordingReader(args.recording)
    except RecordingError as exc:
        return fail(str(exc), "recording error")
    try:
        pipeline = build_pipeline(config)
    except (OSError, ValueError) as exc:  # ModelError (a ValueError): the model does not load
        # the first line only: onnxruntime's messages run on
        first = (str(exc).splitlines() or [type(exc).__name__])[0]
        where = f"--model {args.model}" if args.model else f"{config.source}: [perception]"
        return fail(f"{where}: {first}", "configuration error")
    out_path = Path(args.out)
    try:
        out = out_path.open("w", encoding="utf-8", buffering=1)  # line-buffered
    except OSError as exc:
        return fail(f"--out {out_path}: cannot write: {exc.strerror or exc}")
    tty = sys.stderr.isatty()
    progress = Progress(f"detect {reader.path.name}").update if tty else None
    stats = DetectStats()
    try:
        with out:
            detect(reader, pipeline, out, progress, _warner(tty), stats)
    except KeyboardInterrupt:
        if tty:
            print(file=sys.stderr)  # below the progress bar
        print(f"{stats.summary()}; interrupted, {stats.frames} lines in {out_path}")
        return EXIT_INTERRUPTED
    except OSError as exc:  # the disk filled, the file went away
        print(stats.summary())
        return fail(f"--out {out_path}: cannot write: {exc.strerror or exc}")
    print(f"{stats.summary()}; written to {out_path}")
    if len(reader) and not stats.processed:
        return fail(f"{reader.path}: no frame of the recording could be read", "recording error")
    return EXIT_OK


def _warner(tty: bool) -> Callable[[str], None]:
    """Print a skipped frame's warning on stderr, on a line of its own (in a terminal the
    progress bar's line is cleared first; it redraws below)."""
    from robotapp.runtime.journal import prefix

    start = "\r\x1b[K" if tty else ""

    def warn(message: str) -> None:
        tag = prefix(sys.stderr, logging.WARNING)
        print(f"{start}{tag}robotapp: warning: {message}", file=sys.stderr)

    return warn
