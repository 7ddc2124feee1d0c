"""Command line: ``mares-ea <command>`` (also ``python -m mares_ea``)."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from . import __version__


def _design(args: argparse.Namespace) -> int:
    from . import mares

    design = mares.paper_design(method=args.method)
    print(design.report())
    return 0


def _reproduce(args: argparse.Namespace) -> int:
    import time

    from .report import reproduce

    start = time.perf_counter()
    reproduce(args.out)
    print(
        f"wrote {args.out}/report.md, metrics.json and figures "
        f"in {time.perf_counter() - start:.1f} s",
        file=sys.stderr,
    )
    print((Path(args.out) / "report.md").read_text())
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="mares-ea",
        description="Eigenstructure-assignment design, simulation and Monte Carlo sweeps "
        "for the MARES AUV pitch-depth controller.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("design", help="design the paper's controller and print its report")
    p.add_argument("--method", choices=("cls", "projection"), default="cls")
    p.set_defaults(func=_design)

    p = sub.add_parser(
        "reproduce",
        help="reproduce the paper (design, Figs. 3-5, claims, second integrator, saturation)",
    )
    p.add_argument("--out", required=True, metavar="DIR", help="output directory")
    p.set_defaults(func=_reproduce)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except (ValueError, OSError) as exc:
        print(f"mares-ea {args.command}: error: {exc}", file=sys.stderr)
        return 1
