"""The ``holdsite`` command line. Each subcommand lives in the module that owns its work and
registers itself through an ``add_parser(subparsers)`` function listed in COMMANDS below."""

from __future__ import annotations

import argparse
import importlib
import sys

# (module, attribute) of each subcommand's add_parser, in the order `--help` lists them.
COMMANDS = [
    ("holdsite.detect_cli", "add_parser"),
    ("holdsite.spy", "add_parser"),
    ("holdsite.analysis.cli", "add_parser"),
    ("holdsite.render_cli", "add_parser"),
    ("holdsite.campaign", "add_parser"),
    ("holdsite.run_cli", "add_parser"),
    ("holdsite.replay", "add_parser"),
    ("holdsite.design", "add_parser"),
    ("holdsite.train", "add_parser"),
]


def build_parser() -> argparse.ArgumentParser:
    from . import __version__

    parser = argparse.ArgumentParser(
        prog="holdsite",
        description="Bin picking with parallel-jaw matched filters (after Matched Filters for Bin Picking, 1984).",
    )
    parser.add_argument("--version", action="version", version=f"holdsite {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for module, attr in COMMANDS:
        getattr(importlib.import_module(module), attr)(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (ValueError, FileNotFoundError, OSError, RuntimeError) as exc:
        # Bad input: one clear line naming the input, exit code 2 (as argparse does for usage errors).
        print(f"holdsite {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
