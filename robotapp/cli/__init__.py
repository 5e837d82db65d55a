"""The command line: ``robotapp run``, ``robotapp check-config``, ``--version``.

Exit codes: 0 clean, 1 runtime failure, 2 configuration or usage error.
"""

from __future__ import annotations

import argparse
import asyncio
import logging
import os
import sys
import time
from pathlib import Path

from robotapp import __version__
from robotapp.resources import CONFIG_DIR, SHIPPED_MODEL
from robotapp.runtime.config import AppConfig, ConfigError, load_config, render_config

EXIT_OK, EXIT_FAILURE, EXIT_USAGE = 0, 1, 2


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # argparse exits 2 on usage errors, as we want
        self.print_usage(sys.stderr)
        self.exit(EXIT_USAGE, f"robotapp: error: {message}\n")


def _parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="robotapp",
        description="People and mobility-aid perception and guidance for a hospital Robotino.",
    )
    parser.add_argument("--version", action="version", version=f"robotapp {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    def add_overrides(p: argparse.ArgumentParser) -> None:
        p.add_argument(
            "--set",
            action="append",
            default=[],
            metavar="SECTION.KEY=VALUE",
            dest="overrides",
            help="override one option (repeatable)",
        )

    def add_config_args(p: argparse.ArgumentParser, positional: bool) -> None:
        if positional:
            p.add_argument("config", metavar="FILE", help="configuration file (TOML)")
        else:
            p.add_argument(
                "--config",
                required=True,
                metavar="FILE",
                help="configuration file (TOML), e.g. config/dry-run.toml",
            )
        add_overrides(p)

    run = sub.add_parser("run", help="run the robot app (drivers from the configuration)")
    add_config_args(run, positional=False)
    check = sub.add_parser("check-config", help="validate a configuration and print it resolved")
    add_config_args(check, positional=True)
    doctor = sub.add_parser(
        "doctor", help="check each configured device once (camera, base, speech, model; no motion)"
    )
    add_config_args(doctor, positional=False)
    doctor.add_argument("--quiet-speech", action="store_true", help="do not speak the test phrase")
    doctor.add_argument(
        "--timeout",
        type=float,
        default=10.0,
        metavar="S",
        help="longest wait for each device (default 10 s)",
    )

    simulate = sub.add_parser(
        "simulate", help="run the app closed loop in a scenario's simulated world (virtual time)"
    )
    simulate.add_argument("scenario", metavar="SCENARIO", help="scenario file (TOML)")
    simulate.add_argument(
        "--config",
        default=None,
        metavar="FILE",
        help="configuration (default: config/sim.toml of this checkout)",
    )
    add_overrides(simulate)
    simulate.add_argument(
        "--realtime", action="store_true", help="run on the real clock instead of virtual time"
    )
    simulate.add_argument(
        "--events",
        default=None,
        metavar="OUT.jsonl",
        help="write the app's events here (JSON lines; same as --set logging.event_log=...)",
    )
    simulate.add_argument(
        "--video",
        default=None,
        metavar="FILE.mp4",
        help="record the operator view of the run, every frame (same as --set view.video=...; "
        "docs/view.md)",
    )
    simulate.add_argument(
        "--quiet", action="store_true", help="do not print each event as a readable line"
    )

    synth = sub.add_parser("synth", help="render a scenario open loop into a recording")
    synth.add_argument("scenario", metavar="SCENARIO", help="scenario file (TOML)")
    synth.add_argument("-o", "--out", required=True, metavar="DIR", help="output folder (new)")
    synth.add_argument(
        "--format",
        choices=("recording", "mobilityaids"),
        default="recording",
        help="the project's recording format (default) or the MobilityAids layout",
    )

    bench = sub.add_parser("bench", help="time the perception pipeline on synthetic qHD frames")
    bench.add_argument("--frames", type=int, default=30, metavar="N", help="frames timed")
    bench.add_argument("--threads", type=int, default=2, metavar="T", help="onnxruntime threads")
    bench.add_argument(
        "--model",
        default=None,
        metavar="FILE",
        help="ONNX detector (default: the untrained reference model)",
    )
    bench.add_argument("--json", default=None, metavar="OUT", help="also write the result here")

    bench.add_argument(
        "--report", default=None, metavar="DIR", help="also write bench.md and runtime.png here"
    )

    evaluate = sub.add_parser("evaluate", help="score the pipeline on labelled data, as the paper")
    evaluate.add_argument(
        "inputs",
        nargs="+",
        metavar="RECORDING_OR_DATASET",
        help="recordings with ground truth (or folders above them), MobilityAids folders "
        "or scenarios",
    )
    evaluate.add_argument("--model", default=None, metavar="FILE", help="ONNX detector")
    evaluate.add_argument(
        "--config",
        default=None,
        metavar="FILE",
        help="take [perception] and [tracking] options from this configuration",
    )
    evaluate.add_argument(
        "--params",
        default=None,
        metavar="FILE",
        help="a file recorded with the result (not used; the tracker's: --tracking-params)",
    )
    evaluate.add_argument(
        "--tracking-params",
        default=None,
        metavar="FILE",
        help="tracking parameter file (robotapp estimate-params; default: [tracking] params "
        "of --config, else config/params/synthetic.toml where it exists, else the "
        "tracker's generic defaults)",
    )
    evaluate.add_argument(
        "--image-set",
        default=None,
        metavar="NAME",
        help="MobilityAids ImageSets list to read (default: all images)",
    )
    evaluate.add_argument(
        "--min-score",
        type=float,
        default=None,
        metavar="S",
        help="lowest detection score ranked in the detector MAP (default 0.05, as "
        "Fast R-CNN's test; the tracker and the framework figures use [perception] "
        "score_threshold)",
    )
    evaluate.add_argument("--json", required=True, metavar="OUT", help="result file (JSON)")
    evaluate.add_argument(
        "--report", default=None, metavar="DIR", help="report.md and PNG plots here"
    )

    estimate = sub.add_parser(
        "estimate-params",
        help="estimate the tracker's parameters (HMM, KF noise) from labelled data",
        description="The paper's way (III-C): measurement model and prior from the "
        "detector's proposals, transitions and KF noise from the ground truth "
        "(robotapp/tools/evaluation/estimate_params.py).",
    )
    estimate.add_argument(
        "--data",
        action="append",
        required=True,
        metavar="DIR",
        help="validation data: a recording, a folder above recordings, a MobilityAids "
        "folder or a scenario (repeatable)",
    )
    estimate.add_argument("--model", required=True, metavar="FILE", help="ONNX detector")
    estimate.add_argument(
        "--out", required=True, metavar="PARAMS.toml", help="e.g. config/params/<name>.toml"
    )
    estimate.add_argument(
        "--frames",
        type=int,
        default=None,
        metavar="N",
        help="run the detector on N frames spread over the data (default: all)",
    )
    estimate.add_argument(
        "--image-set",
        default="val",
        metavar="NAME",
        help="MobilityAids ImageSets list of --data (if present; default val)",
    )
    estimate.add_argument(
        "--alpha",
        type=float,
        default=1.0,
        metavar="A",
        help="Dirichlet pseudo-counts on unobserved class transitions (default 1)",
    )

    train = sub.add_parser(
        "train",
        help="train the Fast R-CNN detector (extra 'train': torch) and export it to ONNX",
        description="Train GoogLeNet-xxs Fast R-CNN on recordings or MobilityAids folders; "
        "runs under torchrun --nproc-per-node N as well (docs/training.md).",
    )
    train.add_argument(
        "--data",
        action="append",
        required=True,
        metavar="DIR",
        help="training data: a recording, a MobilityAids folder, or a folder above recordings "
        "(repeatable)",
    )
    train.add_argument("--out", required=True, metavar="MODEL.onnx", help="exported model")
    train.add_argument(
        "--val",
        action="append",
        default=[],
        metavar="DIR",
        help="validation data, same kinds (repeatable); MAP every --val-every iterations",
    )
    train.add_argument(
        "--image-set",
        default="train",
        metavar="NAME",
        help="MobilityAids ImageSets list of --data (if present; default train)",
    )
    train.add_argument(
        "--val-image-set",
        default="val",
        metavar="NAME",
        help="MobilityAids ImageSets list of --val (if present; default val)",
    )
    train.add_argument("--iterations", type=int, default=20000, metavar="N")
    train.add_argument("--images-per-batch", type=int, default=2, metavar="N")
    train.add_argument("--rois-per-batch", type=int, default=128, metavar="R")
    train.add_argument("--lr", type=float, default=0.001, help="SGD learning rate (paper 0.001)")
    train.add_argument("--momentum", type=float, default=0.9, help="SGD momentum (paper 0.9)")
    train.add_argument(
        "--lr-step",
        type=float,
        default=0.75,
        metavar="F",
        help="multiply the rate by 0.1 after this fraction of the iterations",
    )
    train.add_argument("--seed", type=int, default=0)
    train.add_argument("--val-every", type=int, default=1000, metavar="K")
    train.add_argument(
        "--val-frames",
        type=int,
        default=200,
        metavar="N",
        help="validation frames scored (spread over --val)",
    )
    train.add_argument("--checkpoint-every", type=int, default=500, metavar="K")
    train.add_argument(
        "--checkpoint-dir", default=None, metavar="DIR", help="default: MODEL.onnx.ckpt/"
    )
    train.add_argument("--resume", action="store_true", help="continue from the checkpoint")
    train.add_argument(
        "--init",
        default=None,
        metavar="CKPT",
        help="fine-tune: start from the weights of this checkpoint (file or folder), "
        "iteration 0, fresh optimiser",
    )
    train.add_argument("--threads", type=int, default=2, help="torch and onnxruntime threads")
    train.add_argument(
        "--feature-stride",
        type=int,
        choices=(8, 16),
        default=16,
        help="backbone output stride (8: pool3 at stride 1)",
    )
    train.add_argument("--width", type=float, default=1.0, help="channel width multiplier")
    train.add_argument(
        "--encoding",
        choices=("fixed", "minmax"),
        default="fixed",
        help="jet over 0.5-8 m (default) or per-frame min-max (the authors')",
    )

    view = sub.add_parser(
        "view",
        help="draw what the robot sees and decides, frame by frame, into a video (extra 'view')",
        description="Run a recording through the perception pipeline and draw each frame: "
        "the depth image with proposals, detections and tracks beside a map with the "
        "robot, the area of interest, tracks, goals and routes (docs/view.md).",
    )
    view.add_argument(
        "recording",
        metavar="RECORDING",
        help="a recording, a scenario file or a MobilityAids folder",
    )
    view.add_argument(
        "--events",
        default=None,
        metavar="EVENTS.jsonl",
        help="the app's event log: the guidance state, decision and last spoken line",
    )
    view.add_argument(
        "--events-offset",
        type=float,
        default=0.0,
        metavar="S",
        help="move the frames this many seconds later against the events (default 0: the "
        "first frame at the 'started' event)",
    )
    view.add_argument(
        "--config",
        default=None,
        metavar="FILE",
        help="take [perception], [tracking], [guidance] and [navigation] from this configuration",
    )
    view.add_argument(
        "--model",
        default=None,
        metavar="FILE",
        help="ONNX detector (default: [perception] model of --config, else models/detector.onnx)",
    )
    view.add_argument("--out", required=True, metavar="FILE.mp4", help="the video (H.264)")

    dataset = sub.add_parser("dataset", help="dataset tools")
    dataset_sub = dataset.add_subparsers(
        dest="dataset_command", metavar="COMMAND", parser_class=_Parser, required=True
    )
    dsynth = dataset_sub.add_parser("synth", help="random scenes into train/val/test splits")
    dsynth.add_argument("--out", required=True, metavar="DIR", help="output folder")
    dsynth.add_argument("--frames", required=True, type=int, metavar="N", help="frames in all")
    dsynth.add_argument("--seed", type=int, default=0, metavar="S", help="dataset seed")
    dsynth.add_argument("--workers", type=int, default=1, metavar="K", help="processes")
    dsynth.add_argument(
        "--frames-per-scene",
        type=int,
        default=10,
        metavar="F",
        help="frames per random scene (5 frames/s)",
    )
    dsynth.add_argument(
        "--format",
        choices=("mobilityaids", "recording"),
        default="mobilityaids",
        help="MobilityAids layout (default) or recordings",
    )
    return parser


def setup_logging(level: str) -> None:
    """Log lines to stdout; no timestamps under systemd (journald adds its own)."""
    fmt = "%(levelname)s %(name)s: %(message)s"
    if not os.environ.get("JOURNAL_STREAM"):
        fmt = "%(asctime)s.%(msecs)03d " + fmt
    logging.basicConfig(
        stream=sys.stdout, level=level.upper(), format=fmt, datefmt="%H:%M:%S", force=True
    )


def _load(path: str, overrides: list[str]) -> AppConfig | None:
    try:
        return load_config(path, overrides)
    except ConfigError as exc:
        print(f"robotapp: configuration error: {exc}", file=sys.stderr)
        return None


def _run(config: AppConfig) -> int:
    from robotapp.runtime.app import App  # imports the drivers: only when running
    from robotapp.world.scenario import ScenarioError

    setup_logging(config.logging.level)
    try:
        app = App(config)
    except ScenarioError as exc:
        print(f"robotapp: scenario error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except ConfigError as exc:
        print(f"robotapp: configuration error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except Exception as exc:
        logging.getLogger("robotapp").error("cannot build the app: %s", exc)
        return EXIT_FAILURE
    return asyncio.run(app.run())


def _synth(args: argparse.Namespace) -> int:
    from robotapp.tools.datasets.synth import MobilityAidsSink, RecordingSink, synthesise
    from robotapp.tools.progress import Progress
    from robotapp.world.scenario import ScenarioError, load_scenario

    try:
        scenario = load_scenario(args.scenario)
    except ScenarioError as exc:
        print(f"robotapp: scenario error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    out = Path(args.out)
    if out.exists() and any(out.iterdir()):
        print(f"robotapp: error: {out} exists and is not empty", file=sys.stderr)
        return EXIT_USAGE
    sink = (
        MobilityAidsSink(out, scenario)
        if args.format == "mobilityaids"
        else RecordingSink(out, scenario)
    )
    stats = synthesise(scenario, sink, Progress(f"synth {scenario.name}").update)
    print(
        f"{out}: {stats.frames} frames of {scenario.name!r} in {stats.seconds:.1f} s "
        f"({stats.fps:.1f} frames/s, rendering {1e3 * stats.render_s / max(stats.frames, 1):.0f}"
        " ms/frame)"
    )
    return EXIT_OK


def _dataset_synth(args: argparse.Namespace) -> int:
    from robotapp.tools.datasets.dataset_synth import synth_dataset
    from robotapp.tools.progress import Progress

    if args.frames < 1 or args.workers < 1 or args.frames_per_scene < 1:
        print(
            "robotapp: error: --frames, --workers and --frames-per-scene must be >= 1",
            file=sys.stderr,
        )
        return EXIT_USAGE
    manifest = synth_dataset(
        Path(args.out),
        args.frames,
        args.seed,
        args.workers,
        args.frames_per_scene,
        args.format,
        Progress("dataset synth").update,
    )
    splits = manifest["splits"]
    assert isinstance(splits, dict)
    summary = ", ".join(f"{name} {split['frames']}" for name, split in splits.items())
    print(f"{args.out}: {manifest['frames']} frames in {manifest['seconds']} s ({summary})")
    return EXIT_OK


def _bench(args: argparse.Namespace) -> int:
    import json

    from robotapp.tools.bench.perception import format_table, run_bench

    if args.frames < 1 or args.threads < 1:
        print("robotapp: error: --frames and --threads must be >= 1", file=sys.stderr)
        return EXIT_USAGE
    model = Path(args.model) if args.model else None
    if model is not None and not model.is_file():
        print(f"robotapp: error: --model {model}: no such file", file=sys.stderr)
        return EXIT_USAGE
    result = run_bench(frames=args.frames, threads=args.threads, model=model)
    print(format_table(result))
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=2) + "\n")
    if args.report:
        from robotapp.tools.evaluation.report import write_bench_report

        print(f"report: {write_bench_report(result, Path(args.report))}")
    return EXIT_OK


def _proposals_config(path: str) -> AppConfig | None:
    """The app configuration at ``path`` for a tool that runs the paper's pipeline: None
    (the error printed) when it does not load or its ``[perception] kind`` is not
    "proposals"."""
    config = _load(path, [])
    if config is None:
        return None
    if config.perception.kind != "proposals":
        print(f'robotapp: error: {path}: [perception] kind must be "proposals"', file=sys.stderr)
        return None
    return config


def _evaluate(args: argparse.Namespace) -> int:
    import dataclasses
    import json

    from robotapp.perception.pipeline import ProposalPipeline, ProposalPipelineConfig
    from robotapp.tools.evaluation.run import (
        DETECTOR_MIN_SCORE,
        collect,
        expand_input,
        open_source,
        score,
        scoring_options,
        tracker_config,
    )
    from robotapp.tools.progress import Progress
    from robotapp.world.sample import default_cache_dir

    options = ProposalPipelineConfig(model="")
    tracking_base = None
    if args.config:
        config = _proposals_config(args.config)
        if config is None:
            return EXIT_USAGE
        options = config.perception.options
        tracking_base = config.tracking
    if args.model:
        options = dataclasses.replace(options, model=str(Path(args.model).resolve()))
    if not options.model or not Path(options.model).is_file():
        print(
            "robotapp: error: a detector model is needed (--model FILE, or [perception] "
            f"model in --config); got {options.model!r}",
            file=sys.stderr,
        )
        return EXIT_USAGE
    params: dict[str, object] = {}
    if args.params:
        try:
            params = {"file": args.params, "text": Path(args.params).read_text()}
        except OSError as exc:
            print(f"robotapp: error: --params {args.params}: {exc}", file=sys.stderr)
            return EXIT_USAGE
    try:  # a TrackerConfig loads its parameter file when made
        tracking = tracker_config(args.tracking_params, tracking_base)
    except ValueError as exc:  # ParamsError names the file and key
        print(f"robotapp: error: tracking parameters: {exc}", file=sys.stderr)
        return EXIT_USAGE
    cache = default_cache_dir()
    sources = []
    for name in args.inputs:
        path = Path(name)
        if not path.exists():
            print(
                f"robotapp: error: {path}: no such recording, dataset or scenario", file=sys.stderr
            )
            return EXIT_USAGE
        try:
            sources.extend(open_source(p, args.image_set, cache) for p in expand_input(path))
        except ValueError as exc:  # RecordingError, DatasetError, ScenarioError
            print(f"robotapp: error: {exc}", file=sys.stderr)
            return EXIT_USAGE
    if args.min_score is not None and not 0.0 <= args.min_score <= 1.0:
        print(
            f"robotapp: error: --min-score must be in [0, 1], got {args.min_score}", file=sys.stderr
        )
        return EXIT_USAGE
    min_score = DETECTOR_MIN_SCORE if args.min_score is None else args.min_score
    run_options, operating = scoring_options(options, min_score)
    pipeline = ProposalPipeline(run_options)
    collected = collect(sources, pipeline, Progress("evaluate").update, tracking, operating)
    result = score(
        collected,
        options.model,
        pipeline.detector.meta.trained,
        {**params, "perception": dataclasses.asdict(options), "detector_min_score": min_score},
    )
    Path(args.json).write_text(json.dumps(result, indent=2, default=str) + "\n")
    det, fw, mot = result["detector"], result["framework"], result["mot"]
    print(
        f"{collected.frames} frames, {result['people']} people: detector MAP {det['map']} "
        f"(at score >= {operating}: {det['map_at_threshold']}), "
        f"framework MAP raw {fw['raw']['map']} / KF {(fw['kf'] or {}).get('map')} / "
        f"KF+HMM {(fw['kf_hmm'] or {}).get('map')}, MOTA {(mot or {}).get('mota')} "
        f"(tracking parameters: {tracking.params or 'generic defaults'}); "
        f"written to {args.json}"
    )
    if args.report:
        from robotapp.tools.evaluation.report import write_report

        print(f"report: {write_report(result, Path(args.report))}")
    return EXIT_OK


def _estimate_params(args: argparse.Namespace, argv: list[str]) -> int:
    import shlex

    from robotapp.perception.pipeline import ProposalPipeline, ProposalPipelineConfig
    from robotapp.tools.evaluation.estimate_params import EstimateError, describe_source, gather
    from robotapp.tools.evaluation.estimate_params import estimate as estimate_params
    from robotapp.tools.evaluation.run import expand_input, open_source
    from robotapp.tools.progress import Progress
    from robotapp.world.sample import default_cache_dir

    if args.frames is not None and args.frames < 1:
        print("robotapp: error: --frames must be >= 1", file=sys.stderr)
        return EXIT_USAGE
    if not (args.alpha >= 0 and args.alpha < float("inf")):
        print(f"robotapp: error: --alpha must be >= 0, got {args.alpha}", file=sys.stderr)
        return EXIT_USAGE
    model = Path(args.model)
    if not model.is_file():
        print(f"robotapp: error: --model {model}: no such file", file=sys.stderr)
        return EXIT_USAGE
    cache = default_cache_dir()
    sources = []
    for name in args.data:
        path = Path(name)
        if not path.exists():
            print(
                f"robotapp: error: --data {path}: no such recording, dataset or scenario",
                file=sys.stderr,
            )
            return EXIT_USAGE
        try:
            sources.extend(open_source(p, args.image_set, cache) for p in expand_input(path))
        except ValueError as exc:  # RecordingError, DatasetError, ScenarioError
            print(f"robotapp: error: --data {path}: {exc}", file=sys.stderr)
            return EXIT_USAGE
    pipeline = ProposalPipeline(ProposalPipelineConfig(model=str(model.resolve())))
    started = time.perf_counter()
    gathered = gather(sources, pipeline, args.frames, Progress("estimate-params").update)
    command = shlex.join(["robotapp", *argv])
    try:
        params = estimate_params(
            gathered,
            alpha=args.alpha,
            source=describe_source(command, args.data, args.model, gathered),
            score_threshold=pipeline.detector.config.score_threshold,
        )
    except EstimateError as exc:
        print(f"robotapp: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    params.extra["wall_s"] = round(time.perf_counter() - started, 1)
    params.save(args.out)
    print(
        f"{gathered.frames} frames, {gathered.proposals} proposals, "
        f"{params.extra['pairs']} detection pairs, {params.extra['transitions']} transitions "
        f"in {params.extra['wall_s']} s; written to {args.out}"
    )
    return EXIT_OK


def _train(args: argparse.Namespace) -> int:
    try:
        from robotapp.tools.train.data import Encoding, TrainDataError
        from robotapp.tools.train.trainer import TrainConfig, train
    except ImportError as exc:
        print(
            f"robotapp: error: training needs torch ({exc}); install the extra: "
            "pip install -e '.[train]'",
            file=sys.stderr,
        )
        return EXIT_USAGE
    from robotapp.tools.progress import Progress

    setup_logging("INFO")
    try:
        config = TrainConfig(
            iterations=args.iterations,
            images_per_batch=args.images_per_batch,
            rois_per_batch=args.rois_per_batch,
            lr=args.lr,
            momentum=args.momentum,
            lr_step=args.lr_step,
            seed=args.seed,
            val_every=args.val_every,
            val_frames=args.val_frames,
            checkpoint_every=args.checkpoint_every,
            threads=args.threads,
            feature_stride=args.feature_stride,
            width=args.width,
            encoding=Encoding(mode=args.encoding),
        )
    except ValueError as exc:
        print(f"robotapp: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    bar: Progress | None = None

    def progress(done: int, total: int, extra: str) -> None:
        nonlocal bar
        if bar is None:  # timing starts at the first iteration, after the data is loaded
            bar = Progress("train", unit="iterations", base=done - 1)
        bar.update(done, total, extra)

    try:
        summary = train(
            args.data,
            args.out,
            config,
            val=args.val,
            image_set=args.image_set,
            val_image_set=args.val_image_set,
            checkpoint_dir=args.checkpoint_dir,
            resume=args.resume,
            progress=progress,
            init=args.init,
        )
    except (TrainDataError, ValueError) as exc:
        print(f"robotapp: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    if int(os.environ.get("RANK", "0")) == 0:
        best = summary["best_validation"]
        print(
            f"trained {summary['iterations']} iterations in {summary['wall_s']} s on "
            f"{summary['train_frames']} frames; "
            + (
                f"best validation MAP {best['map']:.4f} at iteration {best['iteration']}; "
                if best
                else "no validation data; "
            )
            + f"model written to {args.out}"
        )
    return EXIT_OK


def _view(args: argparse.Namespace) -> int:
    import dataclasses

    try:
        from robotapp.tools.replay import replay
    except ImportError as exc:  # the extra 'view' (MissingExtraError says what to install)
        print(f"robotapp: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    from behaviors.guidance import GuidanceConfig
    from robotapp.perception.pipeline import ProposalPipelineConfig
    from robotapp.tools.progress import Progress
    from robotapp.view.errors import ViewError

    options = ProposalPipelineConfig(model="")
    tracking = guidance = navigation = None
    if args.config:
        config = _proposals_config(args.config)
        if config is None:
            return EXIT_USAGE
        options, tracking = config.perception.options, config.tracking
        navigation = config.navigation
        if isinstance(config.guidance.options, GuidanceConfig):  # else: the defaults' area
            guidance = config.guidance.options
    shipped = SHIPPED_MODEL
    model = args.model or options.model or str(shipped)
    if not Path(model).is_file():
        print(f"robotapp: error: detector model {model}: no such file", file=sys.stderr)
        return EXIT_USAGE
    options = dataclasses.replace(options, model=str(Path(model).resolve()))
    out = Path(args.out)
    if out.suffix.lower() != ".mp4":
        print(f"robotapp: error: --out {out}: the video must be an .mp4 file", file=sys.stderr)
        return EXIT_USAGE
    started = time.perf_counter()
    try:
        frames = replay(
            args.recording,
            out,
            args.events,
            perception=options,
            tracking=tracking,
            guidance=guidance,
            navigation=navigation,
            events_offset_s=args.events_offset,
            progress=Progress("view").update,
        )
    except (ViewError, ImportError) as exc:  # bad input, or the extra is missing
        print(f"robotapp: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    print(f"{out}: {frames} frames in {time.perf_counter() - started:.1f} s")
    return EXIT_OK


def _simulate(args: argparse.Namespace) -> int:
    config_path = args.config or str(CONFIG_DIR / "sim.toml")
    scenario = Path(args.scenario).resolve()
    overrides = [f"camera.scenario={scenario}", *args.overrides]
    if args.realtime:
        overrides.append("service.clock=monotonic")
    if args.events:
        overrides.append(f"logging.event_log={Path(args.events).resolve()}")
    if args.video:
        overrides.append(f"view.video={Path(args.video).resolve()}")
    if not args.quiet:
        overrides.append("logging.echo_events=true")
    config = _load(config_path, overrides)
    if config is None:
        return EXIT_USAGE
    started = time.perf_counter()
    code = _run(config)
    print(f"simulated {scenario.name} in {time.perf_counter() - started:.1f} s of real time")
    return code


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    if args.command is None:
        _parser().print_help()
        return EXIT_USAGE
    if args.command == "synth":
        return _synth(args)
    if args.command == "dataset":
        return _dataset_synth(args)
    if args.command == "simulate":
        return _simulate(args)
    if args.command == "bench":
        return _bench(args)
    if args.command == "evaluate":
        return _evaluate(args)
    if args.command == "train":
        return _train(args)
    if args.command == "doctor":
        from robotapp.runtime.doctor import doctor_main

        return doctor_main(args)
    if args.command == "view":
        return _view(args)
    if args.command == "estimate-params":
        return _estimate_params(args, sys.argv[1:] if argv is None else list(argv))
    config = _load(args.config, args.overrides)
    if config is None:
        return EXIT_USAGE
    if args.command == "check-config":
        sys.stdout.write(render_config(config))
        return EXIT_OK
    return _run(config)


if __name__ == "__main__":
    sys.exit(main())
