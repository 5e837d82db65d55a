"""``robotapp import``'s work: which importer a source takes, its options from the command
line's arguments, and ``--list``."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from robotapp.tools.importers.common import (
    ImportFailure,
    ImportReport,
    IntrinsicsRequest,
    MountRequest,
)
from robotapp.tools.importers.image_folder import FolderOptions, import_folder, list_images
from robotapp.tools.importers.rosbag import BagOptions, import_bag, is_bag, list_bag
from robotapp.tools.progress import Progress


def list_source(source: Path) -> list[str]:
    """``--list``: a bag's topics, or a folder's images."""
    if is_bag(source):
        return list_bag(source)
    if not source.is_dir():
        raise ImportFailure(f"{source}: neither a bag (.bag, .db3, .mcap) nor a folder")
    images = list_images(source)
    shown = [f"  {p.name}" for p in images[:5]]
    if len(images) > 6:
        shown.append(f"  ... ({len(images) - 6} more)")
    if len(images) > 5:
        shown.append(f"  {images[-1].name}")
    return [f"{source}: {len(images)} PNG/PGM images, in this order:", *shown]


def run_import(source: Path, out: Path, args: dict[str, Any]) -> ImportReport:
    """Import ``source`` into the new recording ``out`` with the command line's ``args``
    (robotapp/cli/import_cmd.py's options, by name); ImportFailure for bad input, and when
    no frame could be imported."""
    intrinsics = IntrinsicsRequest(
        args.get("camera"), args.get("fx"), args.get("fy"), args.get("cx"), args.get("cy")
    )
    mount = MountRequest(
        auto=args.get("mount") == "auto",
        height_m=args.get("mount_height"),
        pitch_deg=args.get("pitch"),
        roll_deg=args.get("roll"),
        auto_frames=args.get("auto_frames") or 5,
    )
    progress = Progress(f"import {source.name}").update
    if is_bag(source):
        report = ImportReport(str(source), "bag", out)
        options = BagOptions(
            depth_topic=args.get("depth_topic") or BagOptions.depth_topic,
            info_topic=args.get("info_topic"),
            odom_topic=args.get("odom_topic") or BagOptions.odom_topic,
            base_frame=args.get("base_frame") or BagOptions.base_frame,
            odom_frame=args.get("odom_frame") or BagOptions.odom_frame,
            fps=args.get("fps"),
        )
        import_bag(source, out, options, intrinsics, mount, report, progress)
    elif source.is_dir():
        report = ImportReport(str(source), "image folder", out)
        options = FolderOptions(
            byte_order=args.get("byte_order") or "auto",
            scale=0.001 if args.get("scale") is None else args["scale"],
            fps=args.get("fps"),
        )
        import_folder(source, out, options, intrinsics, mount, report, progress)
    else:
        raise ImportFailure(f"{source}: neither a bag (.bag, .db3, .mcap) nor a folder")
    if report.frames == 0:
        reasons = "; ".join(f"{r}: {n}" for r, n in report.skipped.most_common()) or "none"
        raise ImportFailure(f"{source}: no frame could be imported (skipped: {reasons})")
    return report
