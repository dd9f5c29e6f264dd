"""The ``pinsts`` command line (SPEC section 6). Every command has ``--help``; ``--json`` prints one
JSON object with the command's summary on stdout. Bad input ends with a one-line error on stderr and
exit status 2, and leaves no output file behind."""

from __future__ import annotations

import argparse
import json
import math
import os
import sys

from .errors import PinstsError
from .viz import add_replay_parser


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"must be a positive finite number, got {text!r}")
    return value


def _check_writable(path: str) -> None:
    folder = os.path.dirname(os.path.abspath(path)) or "."
    if not os.path.isdir(folder):
        raise PinstsError(f"cannot write {path}: folder {folder} does not exist")
    if not os.access(folder, os.W_OK):
        raise PinstsError(f"cannot write {path}: folder {folder} is not writable")
    if os.path.isdir(path):
        raise PinstsError(f"cannot write {path}: it is a folder")


def cmd_urdf(args) -> dict:
    from .anthropometry import check_subject
    from .urdf import write_urdf

    check_subject(args.mass, args.height)
    _check_writable(args.output)
    try:
        write_urdf(args.output, args.agent, args.mass, args.height)
    except OSError as e:
        raise PinstsError(f"cannot write {args.output}: {e.strerror}") from None
    summary = {"agent": args.agent, "mass": args.mass, "height": args.height, "output": args.output}
    if not args.json:
        print(f"wrote {args.output} ({args.agent}, {args.mass:g} kg, {args.height:g} m)")
    return summary


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="pinsts",
        description="Robot-assisted sit-to-stand by optimal control (emulation + imitation).",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser(
        "urdf",
        help="write an anthropometric URDF (Table I) for a human or the robot",
        description="Generate a planar five-link URDF from a total mass and height (paper Table I: "
        "segment lengths and masses in proportion, inertias scaled from the 80 kg / 1.8 m reference).",
    )
    p.add_argument("--agent", choices=["human", "robot"], required=True, help="which agent")
    p.add_argument("--mass", type=float, required=True, help="total body mass [kg], 20 to 300")
    p.add_argument("--height", type=float, required=True, help="body height [m], 1.0 to 2.5")
    p.add_argument("--output", required=True, help="URDF file to write (written atomically)")
    p.add_argument("--json", action="store_true", help="print a JSON summary on stdout")
    p.set_defaults(func=cmd_urdf)
    add_replay_parser(sub)  # pinsts.viz defers meshcat's imports to the replay itself
    return parser




def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        summary = args.func(args)
    except PinstsError as e:
        print(f"pinsts {args.command}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"pinsts {args.command}: interrupted", file=sys.stderr)
        return 130
    if getattr(args, "json", False):
        print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
