"""``robotapp train``: the Fast R-CNN training loop (paper III-B), one process or many.

One iteration: N images (``images_per_batch``), R/N ROIs sampled from each
(:mod:`robotapp.tools.train.sampling`), a random horizontal flip per image, the
multi-task loss of Fast R-CNN

    L = L_cls(p, u) + lambda [u >= 1] L_loc(t^u, v)

(cross-entropy over background + 5 classes; smooth L1, beta 1, on the normalised
deltas of the true class u, summed over coordinates, averaged over the R ROIs;
lambda = 1), SGD with momentum (paper: lr 0.001, momentum 0.9; weight decay 5e-4 as
Fast R-CNN) and a step decay of the rate by ``lr_gamma`` at ``lr_step`` of the run.

Image order: rank k of W processes holds images k, k + W, k + 2W, ... of all and
reads them, in its epoch e, in the permutation drawn from (seed, e) (one process) or
(seed, e, k) (several); ROI sampling and flips draw from (seed, k, iteration). So a
run is a function of its seed and of W, and resuming from a checkpoint continues the
same sequence.

Several processes: under ``torchrun --nproc-per-node N`` (environment ``WORLD_SIZE``
> 1) the model is wrapped in ``DistributedDataParallel`` (backend NCCL on CUDA,
gloo on CPU), each rank loads only its share of the images, and rank 0 alone
validates, writes checkpoints and exports. Batch normalisation uses each rank's own
images (no SyncBatchNorm: with N images per rank it behaves as on one machine).

Every ``val_every`` iterations (and at the end) rank 0 exports the model to ONNX and
runs the whole inference pipeline (:class:`~robotapp.perception.pipeline.ProposalPipeline`:
region proposals, ONNX Runtime, the paper's vote and NMS) on up to ``val_frames``
validation frames, scored by :mod:`robotapp.tools.evaluation` (VOC AP @ IoU 0.5, every
detection down to score 0.05 ranked; ``map_at_threshold`` at the deployed 0.9): the
same figures ``robotapp evaluate`` gives. The exported model of the best validation MAP is
``--out`` (the last one when there is no validation data).

Checkpoints (``checkpoint.pt`` in the checkpoint folder, written atomically every
``checkpoint_every`` iterations and at the end): model, optimiser, iteration,
configuration, validation history. ``resume`` continues from it.

Fine-tuning (``init``): the weights of an earlier run's checkpoint (a ``checkpoint.pt``
or the folder holding one) start a new run: iteration 0, a fresh optimiser and
learning-rate schedule, an empty history (the paper initialised from a pre-trained
network the same way). A resumed run's own checkpoint takes precedence over ``init``,
so a fine-tuning run can be interrupted and resumed with the same command.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math
import os
import platform
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.distributed as dist
import torch.nn.functional as F

from robotapp.perception.detection.model_meta import BBOX_MEANS, BBOX_STDS, ModelMeta
from robotapp.tools.train.data import Encoding, TrainImage, class_counts, find_sources, load_images
from robotapp.tools.train.export import to_onnx
from robotapp.tools.train.network import FastRCNN
from robotapp.tools.train.sampling import SamplingConfig, sample_rois

log = logging.getLogger(__name__)

PIXEL_MEAN = (127.5, 127.5, 127.5)
PIXEL_SCALE = (1 / 127.5, 1 / 127.5, 1 / 127.5)
CHECKPOINT = "checkpoint.pt"


class CheckpointError(ValueError):
    """A checkpoint that cannot be resumed from (names the file and why)."""


@dataclass(frozen=True)
class TrainConfig:
    """Training parameters (module docstring); defaults follow the paper and Fast R-CNN."""

    iterations: int = 20000
    images_per_batch: int = 2
    rois_per_batch: int = 128
    lr: float = 0.001
    momentum: float = 0.9
    weight_decay: float = 0.0005
    lr_step: float = 0.75
    lr_gamma: float = 0.1
    loc_weight: float = 1.0
    seed: int = 0
    flip: bool = True
    val_every: int = 1000
    val_frames: int = 200
    checkpoint_every: int = 500
    log_every: int = 50
    threads: int = 2
    feature_stride: int = 16
    width: float = 1.0
    encoding: Encoding = field(default_factory=Encoding)
    sampling: SamplingConfig = field(default_factory=SamplingConfig)

    def __post_init__(self) -> None:
        for name in (
            "val_frames",
            "iterations",
            "images_per_batch",
            "rois_per_batch",
            "val_every",
            "checkpoint_every",
            "log_every",
            "threads",
        ):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
        if self.rois_per_batch < self.images_per_batch:
            raise ValueError("rois_per_batch must be >= images_per_batch")
        if not (self.lr > 0 and 0 <= self.momentum < 1 and self.weight_decay >= 0):
            raise ValueError("need lr > 0, 0 <= momentum < 1, weight_decay >= 0")
        if not 0.0 <= self.lr_step <= 1.0:
            raise ValueError(
                f"lr_step is a fraction of the iterations in [0, 1], got {self.lr_step}"
            )
        if not self.width > 0:
            raise ValueError(f"width must be > 0, got {self.width}")
        if self.feature_stride not in (8, 16):
            raise ValueError(f"feature_stride must be 8 or 16, got {self.feature_stride}")

    def learning_rate(self, iteration: int) -> float:
        """lr, times lr_gamma from iteration lr_step * iterations on."""
        return self.lr * (self.lr_gamma if iteration >= self.lr_step * self.iterations else 1.0)


@dataclass
class Context:
    """Where this process stands in a (possibly distributed) run."""

    rank: int = 0
    world: int = 1
    device: torch.device = field(default_factory=lambda: torch.device("cpu"))

    @property
    def main(self) -> bool:
        return self.rank == 0


def start_distributed() -> Context:
    """Join the process group when run under torchrun (WORLD_SIZE > 1)."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world <= 1:
        return Context()
    cuda = torch.cuda.is_available()
    dist.init_process_group(backend="nccl" if cuda else "gloo")
    rank = dist.get_rank()
    local = int(os.environ.get("LOCAL_RANK", rank))
    device = torch.device(f"cuda:{local}") if cuda else torch.device("cpu")
    if cuda:
        torch.cuda.set_device(device)
    return Context(rank=rank, world=dist.get_world_size(), device=device)


def model_meta(config: TrainConfig, description: str) -> ModelMeta:
    enc = config.encoding
    return ModelMeta(
        input_height=enc.input_size[0],
        input_width=enc.input_size[1],
        encoding="jet-fixed" if enc.mode == "fixed" else "jet-minmax",
        encoding_range_m=enc.range_m if enc.mode == "fixed" else None,
        pixel_mean=PIXEL_MEAN,
        pixel_scale=PIXEL_SCALE,
        bbox_means=BBOX_MEANS,
        bbox_stds=BBOX_STDS,
        trained=True,
        description=description,
        camera=enc.camera,
    )


class Batcher:
    """Turns a rank's images into minibatches (module docstring: image order)."""

    def __init__(self, images: list[TrainImage], config: TrainConfig, ctx: Context) -> None:
        self.images = images  # this rank's images
        self.config = config
        self.ctx = ctx
        self._perms: dict[int, np.ndarray] = {}
        self.means = np.asarray(BBOX_MEANS)
        self.stds = np.asarray(BBOX_STDS)
        self.pixel_mean = torch.tensor(PIXEL_MEAN).view(1, 3, 1, 1)
        self.pixel_scale = torch.tensor(PIXEL_SCALE).view(1, 3, 1, 1)

    def _order(self, epoch: int) -> np.ndarray:
        if epoch not in self._perms:
            key = [self.config.seed, epoch] + ([self.ctx.rank] if self.ctx.world > 1 else [])
            self._perms = {epoch: np.random.default_rng(key).permutation(len(self.images))}
        return self._perms[epoch]

    def indices(self, iteration: int) -> list[int]:
        """Positions, in this rank's images, of the images of ``iteration``."""
        n = self.config.images_per_batch
        out = []
        for j in range(iteration * n, (iteration + 1) * n):
            epoch, at = divmod(j, len(self.images))
            out.append(int(self._order(epoch)[at]))
        return out

    def batch(
        self, iteration: int
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """(images (N,3,H,W), rois (K,5), labels (K,), targets (K,4)) of one iteration."""
        cfg = self.config
        rng = np.random.default_rng([cfg.seed, self.ctx.rank, iteration])
        per_image = cfg.rois_per_batch // cfg.images_per_batch
        pixels, rois, labels, targets = [], [], [], []
        for b, i in enumerate(self.indices(iteration)):
            im = self.images[i]
            h, w = im.image.shape[:2]
            image, boxes, cands = im.image, im.boxes, im.candidates
            if cfg.flip and rng.random() < 0.5:
                image = image[:, ::-1]
                boxes = np.stack([w - boxes[:, 2], boxes[:, 1], w - boxes[:, 0], boxes[:, 3]], 1)
                cands = np.stack([w - cands[:, 2], cands[:, 1], w - cands[:, 0], cands[:, 3]], 1)
            s = sample_rois(
                cands, boxes, im.labels, per_image, rng, self.means, self.stds, cfg.sampling, (h, w)
            )
            pixels.append(torch.from_numpy(np.ascontiguousarray(image)))
            rois.append(np.concatenate([np.full((len(s.boxes), 1), b, np.float32), s.boxes], 1))
            labels.append(s.labels)
            targets.append(s.targets)
        x = torch.stack(pixels).permute(0, 3, 1, 2).float()
        x = (x - self.pixel_mean) * self.pixel_scale
        return (
            x.to(self.ctx.device),
            torch.from_numpy(np.concatenate(rois)).to(self.ctx.device),
            torch.from_numpy(np.concatenate(labels)).to(self.ctx.device),
            torch.from_numpy(np.concatenate(targets)).to(self.ctx.device),
        )


def fast_rcnn_loss(
    logits: torch.Tensor,
    deltas: torch.Tensor,
    labels: torch.Tensor,
    targets: torch.Tensor,
    loc_weight: float = 1.0,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """(L, L_cls, L_loc) of Fast R-CNN (module docstring)."""
    cls_loss = F.cross_entropy(logits, labels)
    fg = torch.nonzero(labels > 0).flatten()
    if fg.numel():
        chosen = deltas.view(len(labels), -1, 4)[fg, labels[fg]]
        loc = F.smooth_l1_loss(chosen, targets[fg], beta=1.0, reduction="sum") / len(labels)
    else:
        loc = deltas.sum() * 0.0
    return cls_loss + loc_weight * loc, cls_loss, loc


def validate(
    model: FastRCNN,
    config: TrainConfig,
    val_paths: list[str],
    image_set: str | None,
    description: str,
) -> dict[str, Any]:
    """Export to a temporary ONNX file and score the whole inference pipeline on the
    validation frames (module docstring); returns MAP and AP per class."""
    from robotapp.perception.pipeline import ProposalPipeline, ProposalPipelineConfig
    from robotapp.tools.evaluation.run import collect, score, scoring_options

    sources = [s for p in val_paths for s in find_sources(p, image_set)]
    limited = _limit(sources, config.val_frames)
    with tempfile.TemporaryDirectory() as tmp:
        path = to_onnx(model, model_meta(config, description), Path(tmp) / "val.onnx")
        options, operating = scoring_options(
            ProposalPipelineConfig(model=str(path), threads=config.threads)
        )
        pipeline = ProposalPipeline(options)
        collected = collect(
            [(s.reader, s.mount, s.description) for s in limited], pipeline, None, None, operating
        )
        result = score(collected, str(path), True, {})
    model.train()
    det = result["detector"]
    return {
        "map": det["map"],
        "ap": det["ap"],
        "map_at_threshold": det["map_at_threshold"],
        "frames": collected.frames,
        "confusion": result["confusion"],
    }


class _Limited:
    """The first ``n`` frames of a reader, every ``step``-th (spread over the source)."""

    def __init__(self, reader: Any, step: int, n: int) -> None:
        self.reader, self.step, self.n = reader, step, n

    def __len__(self) -> int:
        return self.n

    def __iter__(self):  # type: ignore[no-untyped-def]
        for k, frame in enumerate(self.reader):
            if k >= self.step * self.n:
                return
            if k % self.step == 0:
                yield frame


def _limit(sources: list[Any], frames: int) -> list[Any]:
    """At most ``frames`` frames over ``sources``, spread evenly."""
    total = sum(len(s.reader) for s in sources)
    if total <= frames:
        return sources
    step = math.ceil(total / frames)
    return [
        dataclasses.replace(s, reader=_Limited(s.reader, step, math.ceil(len(s.reader) / step)))
        for s in sources
    ]


def load_weights(model: torch.nn.Module, init: Path, device: torch.device) -> None:
    """Load only the model weights of the checkpoint ``init`` (a file, or a folder
    holding ``checkpoint.pt``) into ``model``; :class:`CheckpointError` if they do not fit."""
    path = init / CHECKPOINT if init.is_dir() else init
    try:
        state = torch.load(path, map_location=device, weights_only=False)
        model.load_state_dict(state["model"])
    except Exception as exc:  # missing file, damaged pickle, other shapes, no "model"
        raise CheckpointError(
            f"{path}: cannot take initial weights from it ({type(exc).__name__}: {exc}); "
            "a checkpoint of another --feature-stride/--width, or not a checkpoint?"
        ) from exc


def _save(path: Path, state: dict[str, Any]) -> None:
    tmp = path.with_name(path.name + ".tmp")
    torch.save(state, tmp)
    tmp.replace(path)


def train(
    data: list[str],
    out: str | Path,
    config: TrainConfig,
    val: list[str] | None = None,
    image_set: str | None = "train",
    val_image_set: str | None = "val",
    checkpoint_dir: str | Path | None = None,
    resume: bool = False,
    progress: Callable[[int, int, str], None] | None = None,
    init: str | Path | None = None,
) -> dict[str, Any]:
    """Train, validate, checkpoint and export (module docstring). Returns the run's
    summary (also written beside ``out`` as ``<out>.json`` by rank 0)."""
    ctx = start_distributed()
    try:
        return _train(
            ctx,
            data,
            Path(out),
            config,
            val or [],
            image_set,
            val_image_set,
            Path(checkpoint_dir) if checkpoint_dir else Path(str(out) + ".ckpt"),
            resume,
            progress,
            Path(init) if init else None,
        )
    finally:
        if ctx.world > 1:
            dist.destroy_process_group()


def _rank_frames(
    ctx: Context,
    data: list[str],
    val: list[str],
    image_set: str | None,
    val_image_set: str | None,
    config: TrainConfig,
) -> tuple[list[Any], int]:
    """This rank's share of the training frames (every world-th from its rank) and the
    number of frames in all; the validation sources are checked now, not at the first
    validation."""
    sources = [s for p in data for s in find_sources(p, image_set)]
    for path in val:
        find_sources(path, val_image_set)
    n_total = sum(len(s.reader) for s in sources)
    mine = set(range(ctx.rank, n_total, ctx.world))
    images = load_images(sources, config.encoding, select=lambda k: k in mine)
    if len(images) < len(mine):
        log.warning(
            "%d of this rank's %d frames were unreadable and are left out",
            len(mine) - len(images),
            len(mine),
        )
    return images, n_total


def _starting_point(
    ctx: Context,
    model: torch.nn.Module,
    optimizer: torch.optim.Optimizer,
    ckpt: Path,
    resume: bool,
    init: Path | None,
) -> tuple[int, list[dict[str, Any]], dict[str, Any] | None]:
    """(first iteration, validation history, best so far): resumed from the checkpoint
    (``resume`` and one exists), else fine-tuned from ``init``'s weights, else fresh."""
    if resume and ckpt.exists():
        try:
            state = torch.load(ckpt, map_location=ctx.device, weights_only=False)
            model.load_state_dict(state["model"])
            optimizer.load_state_dict(state["optimizer"])
            start = (state["iteration"], state["history"], state["best"])
        except Exception as exc:  # torch raises RuntimeError, pickle its own, dicts KeyError
            raise CheckpointError(
                f"{ckpt}: cannot resume from it ({type(exc).__name__}: {exc}); a checkpoint "
                "of another --feature-stride/--width, or a damaged file?"
            ) from exc
        if ctx.main:
            log.info("resumed from %s at iteration %d", ckpt, start[0])
        return start
    if init is not None:
        load_weights(model, init, ctx.device)
        if ctx.main:
            log.info("weights from %s (fine-tuning: iteration 0, fresh optimiser)", init)
    elif resume and ctx.main:
        log.info("no checkpoint at %s: starting from scratch", ckpt)
    return 0, [], None


def _step(
    it: int,
    net: torch.nn.Module,
    optimizer: torch.optim.Optimizer,
    batcher: Batcher,
    config: TrainConfig,
) -> tuple[float, float, float]:
    """One SGD step at iteration ``it``: (loss, classification loss, localisation loss)."""
    for group in optimizer.param_groups:
        group["lr"] = config.learning_rate(it)
    x, rois, labels, targets = batcher.batch(it)
    logits, deltas = net(x, rois)
    loss, cls_loss, loc_loss = fast_rcnn_loss(logits, deltas, labels, targets, config.loc_weight)
    if not torch.isfinite(loss):
        raise FloatingPointError(f"iteration {it}: loss is {loss.item()} (diverged)")
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    optimizer.step()
    return float(loss.item()), float(cls_loss.item()), float(loc_loss.item())


def _distributed(model: torch.nn.Module, ctx: Context) -> torch.nn.Module:
    """The module the steps run: ``model`` itself, or wrapped for DDP when world > 1."""
    if ctx.world == 1:
        return model
    return torch.nn.parallel.DistributedDataParallel(
        model, device_ids=[ctx.device.index] if ctx.device.type == "cuda" else None
    )


def _train(
    ctx: Context,
    data: list[str],
    out: Path,
    config: TrainConfig,
    val: list[str],
    image_set: str | None,
    val_image_set: str | None,
    ckpt_dir: Path,
    resume: bool,
    progress: Callable[[int, int, str], None] | None,
    init: Path | None = None,
) -> dict[str, Any]:
    torch.set_num_threads(config.threads)
    started = time.perf_counter()
    images, n_total = _rank_frames(ctx, data, val, image_set, val_image_set, config)
    counts = class_counts(images)
    if ctx.main:
        log.info("training on %d frames (this rank %d): %s", n_total, len(images), counts)
    batcher = Batcher(images, config, ctx)

    torch.manual_seed(config.seed)
    model = FastRCNN(config.feature_stride, config.width).to(ctx.device)
    optimizer = torch.optim.SGD(
        model.parameters(), lr=config.lr, momentum=config.momentum, weight_decay=config.weight_decay
    )
    ckpt = ckpt_dir / CHECKPOINT
    start_it, history, best = _starting_point(ctx, model, optimizer, ckpt, resume, init)
    net = _distributed(model, ctx)
    model.train()
    description = f"GoogLeNet-xxs Fast R-CNN trained by robotapp train on {', '.join(data)}"
    if ctx.main:
        ckpt_dir.mkdir(parents=True, exist_ok=True)

    def checkpoint(iteration: int) -> None:
        if ctx.main:
            _save(
                ckpt,
                {
                    "model": model.state_dict(),
                    "optimizer": optimizer.state_dict(),
                    "iteration": iteration,
                    "history": history,
                    "best": best,
                    "config": dataclasses.asdict(config),
                },
            )

    def evaluate(iteration: int) -> None:
        nonlocal best
        if ctx.main and val:
            result = validate(model, config, val, val_image_set, description)
            result["iteration"] = iteration
            history.append(result)
            log.info(
                "iteration %d: validation MAP %s, AP %s", iteration, result["map"], result["ap"]
            )
            if result["map"] is not None and (best is None or result["map"] > best["map"]):
                best = {"map": result["map"], "ap": result["ap"], "iteration": iteration}
                to_onnx(
                    model,
                    model_meta(config, description),
                    out,
                    _training(
                        config, data, val, iteration, n_total, counts, best, ctx, started, init
                    ),
                )
        if ctx.world > 1:
            dist.barrier()

    smoothed: float | None = None
    last = start_it
    for it in range(start_it, config.iterations):
        value, cls_loss, loc_loss = _step(it, net, optimizer, batcher, config)
        smoothed = value if smoothed is None else 0.98 * smoothed + 0.02 * value
        last = it + 1
        if ctx.main and progress is not None:
            progress(last, config.iterations, f"loss {smoothed:.3f}")
        if ctx.main and (last % config.log_every == 0):
            lr = config.learning_rate(it)
            log.info(
                "iteration %d/%d: loss %.4f (cls %.4f, loc %.4f), lr %g",
                *(last, config.iterations, smoothed, cls_loss, loc_loss, lr),
            )
        if last % config.val_every == 0 and last < config.iterations:
            evaluate(last)
        if last % config.checkpoint_every == 0:
            checkpoint(last)
    evaluate(last)
    checkpoint(last)
    summary = _training(config, data, val, last, n_total, counts, best, ctx, started, init)
    summary["history"] = history
    if ctx.main:
        if best is None:  # no validation data: ship the last weights
            to_onnx(model, model_meta(config, description), out, summary | {"history": None})
        Path(str(out) + ".json").write_text(json.dumps(summary, indent=2) + "\n")
    return summary


def _training(
    config: TrainConfig,
    data: list[str],
    val: list[str],
    iteration: int,
    n_total: int,
    counts: dict[str, int],
    best: dict[str, Any] | None,
    ctx: Context,
    started: float,
    init: Path | None = None,
) -> dict[str, Any]:
    """What the model's ``robotapp.training`` metadata and ``<out>.json`` record."""
    return {
        "iterations": iteration,
        "init": str(init) if init is not None else None,
        "config": json.loads(json.dumps(dataclasses.asdict(config))),
        "data": data,
        "val": val,
        "train_frames": n_total,
        "train_instances_this_rank": counts,
        "best_validation": best,
        "processes": ctx.world,
        "device": str(ctx.device),
        "hardware": f"{platform.machine()} {platform.processor() or ''} "
        f"{os.cpu_count()} CPUs".strip(),
        "torch": torch.__version__,
        "wall_s": round(time.perf_counter() - started, 1),
    }
