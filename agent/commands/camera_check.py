"""``ephe-agent camera-check``: what the approach task's detector sees, and the scale ``a``.

    ephe-agent camera-check --camera 0|URL [--camera-hsv H_LO H_HI S_LO V_LO] [--camera-a A]
                            [--distance 0.5] [--frames 60] [--save view.png]

The measurement is agent/bridge/camera_check.py's; docs/real-robot.md, "Camera colour and a".
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path
from typing import Any

from agent.bridge.camera_check import describe, measure, read_frames, view_with_mask
from ephe.cli.logs import add_logging

log = logging.getLogger("ephe.agent.camera_check")


def add_detector(p: argparse.ArgumentParser) -> None:
    """The approach task's detector: its scale ``a`` and the target's colour range."""
    p.add_argument(
        "--camera-a",
        type=float,
        default=None,
        help="D = a/√S's scale (S in frame widths²); default: the model camera's",
    )
    p.add_argument(
        "--camera-hsv",
        type=int,
        nargs=4,
        default=None,
        metavar=("HUE_LOW", "HUE_HIGH", "SAT_LOW", "VAL_LOW"),
        help="the target's OpenCV HSV range (hue wraps if low > high); default 170 10 100 60",
    )


def add_camera_check(sub: Any) -> None:
    p = sub.add_parser(
        "camera-check", help="show what the approach task's detector sees; suggest --camera-a"
    )
    p.add_argument("--camera", required=True, help="camera device index or stream URL")
    add_detector(p)
    p.add_argument("--distance", type=float, default=0.5, help="m, the target on the optical axis")
    p.add_argument("--frames", type=int, default=60, help="frames to read")
    p.add_argument("--save", type=Path, default=None, help="write the last frame and its mask")
    add_logging(p)
    p.set_defaults(func=cmd_camera_check)


def cmd_camera_check(args: argparse.Namespace) -> int:
    import cv2

    from agent.bridge.camera_source import capture_source
    from agent.bridge.robot_tasks import blob_params

    params = blob_params(args.camera_a, args.camera_hsv)
    frames, errors = read_frames(capture_source(args.camera), args.frames)
    for e in errors:
        log.warning("%s", e)
    if not frames:
        return 1
    check = measure(frames, params, args.distance)
    for k, d in enumerate(check.detections):
        print(f"{k:4d}  {describe(d)}")
    found = len(check.found)
    print(f"target's colour found in {found} of {len(frames)} frames", end="")
    if found:
        print(
            f"; mean S {check.mean_S:.5f} frame widths²; with the target {args.distance:g} m "
            f"away on the optical axis, a = {check.a:.5g} (now {params.readout.a:.5g})"
        )
    else:
        print("; widen --camera-hsv or bring the target into view")
    if args.save is not None:
        cv2.imwrite(str(args.save), view_with_mask(frames[-1], params))
        print(f"wrote {args.save} (left: the frame; right: the detector's mask)")
    return 0 if found else 1
