"""``holdsite detect IMAGE``: holdsites in one gray or depth image, as JSON and an overlay."""

from __future__ import annotations

import json
import sys

from . import DetectorConfig, detect, overlay, read_image, write_image
from .imageio import read_depth_scale
from .config import load_detector_config

OVERLAY_SCALE = 4        # the overlay enlarges the image this many times...
OVERLAY_MAX_SIDE = 2048  # ...up to this many pixels on its longer side (a 4000 px image took 1.9 GB at 4x)


def add_parser(sub) -> None:
    p = sub.add_parser("detect", help="find holdsites in a gray (8-bit) or depth (16-bit) image",
                       description="Find parallel-jaw holdsites in one image with the PJ matched filter.")
    p.add_argument("image", help="8-bit gray PNG/PGM, or 16-bit depth PNG (higher is brighter)")
    p.add_argument("--json", action="store_true", help="print the holdsites as JSON (default: a table)")
    p.add_argument("--overlay", metavar="OUT.png", help="write a picture with the jaws drawn at each holdsite, the image enlarged 4x "
                   f"(less, or reduced, to keep its longer side within {OVERLAY_MAX_SIDE} px)")
    p.add_argument("--config", metavar="FILE.toml", help="TOML file with a [detector] table (W, Lm, Lp, S, T, D, stride, angle_method)")
    p.add_argument("--invert-depth", action="store_true", help="16-bit input grows away from the camera: flip it")
    p.add_argument("--depth-mm-per-count", type=float, metavar="MM",
                   help="16-bit depth: mm per count (T and magnitudes are then in mm); default: the PNG's own "
                        "depth_mm_per_count text chunk, else the config's [detector] depth_mm_per_count (0.1)")
    p.add_argument("--stride", type=int, help="override the output sampling step (1 = full resolution)")
    p.add_argument("--filter", metavar="FILTER.json", help="re-rank the PJ candidates with this matched filter "
                   "(holdsite design-filter / train); JSON then adds score and pj_rank")
    p.add_argument("--candidates", type=int, default=10, help="with --filter: PJ candidates re-ranked (default 10)")
    p.add_argument("--pj-sizes", action="store_true", help="with --filter: use the file's PJ window (W, Lm, Lp)")
    p.set_defaults(func=run)


def _depth_scale(args, config, image):
    """The detector configuration with the depth scale of a 16-bit image, and where it came from:
    --depth-mm-per-count, else the PNG's own text chunk, else the config file's or the default."""
    if image.dtype.name != "uint16":
        if args.depth_mm_per_count is not None:
            raise ValueError(f"--depth-mm-per-count applies to 16-bit depth images; {args.image} is {image.dtype.name}")
        return config, None
    if args.depth_mm_per_count is not None:
        scale, source = args.depth_mm_per_count, "--depth-mm-per-count"
    else:
        scale = read_depth_scale(args.image)
        source = f"{args.image} (its depth_mm_per_count text chunk)"
        if scale is None:
            return config, ("[detector] depth_mm_per_count of " + args.config) if _sets_depth_scale(args.config) else "the default"
    try:
        return DetectorConfig(**{**config.to_dict(), "depth_mm_per_count": float(scale)}), source
    except ValueError as exc:
        raise ValueError(f"{source}: {exc}") from None


def _sets_depth_scale(path) -> bool:
    if not path:
        return False
    from .config import load_toml

    return "depth_mm_per_count" in load_toml(path).get("detector", {})


def run(args) -> int:
    config = load_detector_config(args.config) if args.config else DetectorConfig()
    if args.stride is not None:
        d = config.to_dict()
        d["stride"] = args.stride
        config = DetectorConfig(**d)
    image = read_image(args.image, invert_depth=args.invert_depth)
    config, depth_scale_from = _depth_scale(args, config, image)
    scored = None
    try:
        if args.filter:
            from . import design

            f = design.load_filter(args.filter)
            if args.pj_sizes:
                d = config.to_dict()
                d.update(W=f.W, Lm=f.Lm, Lp=f.Lp)
                config = DetectorConfig(**d)
            scored = design.detect(image, f, config, candidates=args.candidates)
            by_pos = {(h.x, h.y): h for h in detect(image, DetectorConfig(**{**config.to_dict(), "S": args.candidates}))}
            sites = [by_pos[(d["x"], d["y"])] for d in scored]
        else:
            sites = detect(image, config)
    except ValueError as exc:  # found by tests/faults/test_fuzz.py: say which file was refused
        if args.filter and str(exc).startswith(args.filter):
            raise
        raise ValueError(f"{args.image}: {exc}") from None
    result = {
        "image": args.image,
        "width": int(image.shape[1]),
        "height": int(image.shape[0]),
        "dtype": image.dtype.name,
        "config": config.to_dict(),
        # T and the magnitudes: gray levels for 8-bit input, mm for 16-bit depth.
        "units": "mm" if image.dtype.name == "uint16" else "gray levels",
        "empty": not sites,
        "holdsites": scored if scored is not None else [h.to_dict() for h in sites],
    }
    if depth_scale_from is not None:
        result["depth_scale_from"] = depth_scale_from
    if args.filter:
        result["filter"] = args.filter
    if args.overlay:
        pic = overlay(image, sites, config, scale=OVERLAY_SCALE, rank_by_order=scored is not None, max_side=OVERLAY_MAX_SIDE)
        if pic.shape[0] < OVERLAY_SCALE * image.shape[0]:
            print(f"holdsite detect: note: {args.image} is {image.shape[1]}x{image.shape[0]} px; the overlay is "
                  f"{pic.shape[1]}x{pic.shape[0]} px (at most {OVERLAY_MAX_SIDE} px on its longer side), "
                  f"not enlarged {OVERLAY_SCALE}x", file=sys.stderr)
        write_image(args.overlay, pic)
    if args.json:
        json.dump(result, sys.stdout, indent=2)
        sys.stdout.write("\n")
    else:
        if not sites:
            unit = " mm" if image.dtype.name == "uint16" else ""
            print(f"{args.image}: no holdsite reaches T = {config.T}{unit} (empty bin)")
        else:
            print(f"{'rank':>4} {'x':>5} {'y':>5} {'angle_deg':>9} {'magnitude':>9}" + ("    score pj_rank" if scored else ""))
            for i, h in enumerate(sites):
                extra = f" {scored[i]['score']:>8.3f} {scored[i]['pj_rank']:>7}" if scored else ""
                print(f"{i + 1:>4} {h.x:>5} {h.y:>5} {h.angle_deg:>9.2f} {h.magnitude:>9.2f}{extra}")
        if args.overlay:
            print(f"overlay written to {args.overlay}")
    return 0
