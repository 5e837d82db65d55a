"""``robotapp import SOURCE -o RECORDING``: a ROS bag (ROS 1 ``.bag``, ROS 2 ``.db3`` or
MCAP) or a folder of 16-bit depth images into the project's recording format
(robotapp/tools/importers/; docs/importing.md)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from robotapp.cli.common import EXIT_FAILURE, EXIT_OK, Subparsers, fail

NAME = "import"

DESCRIPTION = (
    "Turn depth data recorded elsewhere into a recording (docs/recording-format.md) that "
    "'robotapp run' (playback), 'view' and 'evaluate' replay. SOURCE is a ROS 1 .bag, a "
    "ROS 2 bag (its folder, a .db3 or an .mcap; read with rosbags, the extra 'ros', no ROS "
    "needed) or a folder of 16-bit PNG or PGM depth images. From a bag: the depth topic "
    "(16UC1 mm or 32FC1 m), its camera_info (the intrinsics), the mount from /tf_static "
    "(base frame -> the images' optical frame) and odometry from /odom or /tf. From a "
    "folder: the intrinsics from --camera or --fx/--fy/--cx/--cy, the mount from "
    "--mount-height/--pitch/--roll or --mount auto (the floor found by RANSAC). Frames that "
    "cannot be decoded are named, skipped and counted; a summary ends the import. Exit "
    "status 2 for bad input (missing source or topic, empty folder, output exists, no "
    "intrinsics, no mount). Every option: docs/importing.md."
)


def add_parser(subparsers: Subparsers) -> None:
    parser = subparsers.add_parser(
        NAME, help="import a ROS bag or a folder of depth images", description=DESCRIPTION
    )
    parser.add_argument(
        "source",
        metavar="SOURCE",
        help="a bag (.bag, .db3, .mcap, a ROS 2 bag folder) or a folder of depth images",
    )
    parser.add_argument("-o", "--out", metavar="RECORDING", help="the new recording folder")
    parser.add_argument(
        "--list",
        action="store_true",
        help="list the bag's topics (types, message counts) or the folder's images, and stop",
    )
    _bag_options(parser)
    _folder_options(parser)
    _mount_options(parser)


def _bag_options(parser: argparse.ArgumentParser) -> None:
    bag = parser.add_argument_group("bags")
    bag.add_argument(
        "--depth-topic",
        default="/kinect2/qhd/image_depth_rect",
        metavar="TOPIC",
        help="the depth images, sensor_msgs/Image (default: %(default)s)",
    )
    bag.add_argument(
        "--info-topic",
        metavar="TOPIC",
        help="their sensor_msgs/CameraInfo (default: camera_info beside the depth topic)",
    )
    bag.add_argument(
        "--odom-topic",
        default="/odom",
        metavar="TOPIC",
        help="nav_msgs/Odometry (default: %(default)s; else /tf odom -> base)",
    )
    bag.add_argument(
        "--base-frame",
        default="base_link",
        metavar="FRAME",
        help="the robot's base frame in /tf (default: %(default)s)",
    )
    bag.add_argument(
        "--odom-frame",
        default="odom",
        metavar="FRAME",
        help="the odometry frame in /tf (default: %(default)s)",
    )


def _folder_options(parser: argparse.ArgumentParser) -> None:
    folder = parser.add_argument_group("image folders")
    folder.add_argument(
        "--byte-order",
        choices=("auto", "big", "little"),
        default="auto",
        help="of the 16-bit values: big (as PNG and PGM store them), little "
        "(bytes swapped), auto (decided on the first image; default)",
    )
    folder.add_argument(
        "--scale",
        type=float,
        default=0.001,
        metavar="M",
        help="metres per pixel unit (default: %(default)s, millimetres)",
    )
    camera = parser.add_argument_group("intrinsics (folders; bags: override camera_info)")
    camera.add_argument(
        "--camera",
        metavar="NAME",
        help="a camera preset: kinect1, "
        "kinect1-ir, kinect2-hd, kinect2-qhd, kinect2-sd (docs/importing.md)",
    )
    for name in ("fx", "fy", "cx", "cy"):
        camera.add_argument(f"--{name}", type=float, metavar="PX", help=f"{name} in pixels")
    parser.add_argument(
        "--fps",
        type=float,
        metavar="HZ",
        help="folders: the frame rate (default: the times in the file names, else 15); bags: "
        "the nominal rate (default: from the stamps)",
    )


def _mount_options(parser: argparse.ArgumentParser) -> None:
    mount = parser.add_argument_group("mount (folders; bags: override /tf_static)")
    mount.add_argument(
        "--mount",
        choices=("auto",),
        help="auto: find the floor by RANSAC in "
        "the first frames and take height, pitch and roll from it",
    )
    mount.add_argument(
        "--mount-height",
        type=float,
        metavar="M",
        help="the optical centre's height above the floor",
    )
    mount.add_argument("--pitch", type=float, metavar="DEG", help="degrees, > 0 looks down")
    mount.add_argument(
        "--roll",
        type=float,
        metavar="DEG",
        help="degrees about the viewing axis, > 0 lifts the camera's left side",
    )
    mount.add_argument(
        "--auto-frames",
        type=int,
        default=5,
        metavar="N",
        help="frames --mount auto looks at (default: %(default)s)",
    )


def run(args: argparse.Namespace) -> int:
    from robotapp.drivers.playback.recording import RecordingError
    from robotapp.tools.importers.common import ImportFailure
    from robotapp.tools.importers.run import list_source, run_import

    source = Path(args.source)
    if not source.exists():
        return fail(f"{source}: no such bag or folder")
    try:
        if args.list:
            print("\n".join(list_source(source)))
            return EXIT_OK
        if not args.out:
            return fail("give the new recording's folder: -o RECORDING")
        out = Path(args.out)
        if out.exists() and (not out.is_dir() or any(out.iterdir())):
            return fail(f"{out} exists and is not an empty folder; not overwriting it")
        report = run_import(source, out, vars(args))
    except ImportFailure as exc:
        return fail(str(exc))
    except (RecordingError, OSError) as exc:
        print(f"robotapp: error: {exc}", file=sys.stderr)
        return EXIT_FAILURE
    print("\n".join(report.lines()))
    return EXIT_OK
