"""``holdsite render OUT.png``: load a simulated bin and write its camera image (and depth)."""

from __future__ import annotations

import json

from . import depth_to_uint16, write_image
from .sim import parse_parts


def add_parser(sub) -> None:
    p = sub.add_parser("render", help="load a simulated bin and write its camera image",
                       description="Drop parts into one bin of the simulated cell, let them settle, and write the "
                                   "bin camera's 8-bit image (and optionally a 16-bit depth image, near is bright).")
    p.add_argument("out", metavar="OUT.png", help="8-bit gray image to write")
    p.add_argument("--seed", type=int, default=0, help="seed of the load (default 0); the same seed gives the same bytes")
    p.add_argument("--parts", action="append", metavar="TYPE:N[,TYPE:N]",
                   help="parts to drop, e.g. connecting_rod:20 or connecting_rod:10,yoke:3; repeatable "
                        "(default connecting_rod:20)")
    p.add_argument("--bin", default="A", choices=["A", "B"], help="which bin (default A)")
    p.add_argument("--size", type=int, default=None, help="image side in pixels (default: the cell's camera, 128)")
    p.add_argument("--field", type=float, default=None, metavar="M",
                   help="side of the camera's square field, m (default: the cell's, 0.36: the floor, the paper's camera; "
                        "0.495 with --size 176 sees the whole bin opening)")
    p.add_argument("--depth", metavar="OUT_D.png", help="also write the depth image (uint16, near is bright; its PNG states depth_mm_per_count)")
    p.add_argument("--json", action="store_true", help="print the load report and pile statistics as JSON")
    p.set_defaults(func=run)


def run(args) -> int:
    from .sim import Cell

    if args.seed < 0:
        raise ValueError(f"--seed must be >= 0, got {args.seed}")
    parts = parse_parts(args.parts or ["connecting_rod:20"])
    cell = Cell(seed=args.seed, image_size=args.size, params={} if args.field is None else {"camera.field": args.field})
    report = cell.load(args.bin, parts)
    gray, depth = cell.render(args.bin, depth=True)
    write_image(args.out, gray)
    if args.depth:
        # near..far over counts 65535..1: the PNG states the scale, so that `holdsite detect` reads
        # it in mm (the sim's depth is in metres).
        near, far = float(depth.min()), float(depth.max())
        scale = (far - near) * 1000.0 / 65534 if far > near else None
        write_image(args.depth, depth_to_uint16(depth, near=near, far=far),
                    depth_mm_per_count=scale if scale is not None and 0 < scale <= 10 else None)
    layers = cell.layers(args.bin)
    info = {**report, "image": args.out, "depth": args.depth, "seed": args.seed, "parts": parts,
            "share_two_layers": float((layers >= 2).mean()), "max_layers": int(layers.max())}
    if args.json:
        print(json.dumps(info, indent=2))
    else:
        print(f"bin {args.bin}: {report['dropped']} parts, settled={report['settled']} after {report['settle_time']:.3f} s "
              f"simulated ({report['wall_seconds']:.2f} s wall); {info['share_two_layers']:.0%} of the floor under >= 2 parts")
        print(f"image written to {args.out}" + (f", depth to {args.depth}" if args.depth else ""))
    return 0
