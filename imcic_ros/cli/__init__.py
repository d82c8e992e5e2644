"""`imcic`: the command-line tool; each command has `--help`.

imcic paper    the paper's experiments under a profile (offline or through the nodes)     cli/runs.py
imcic run      one experiment through the ROS 2 nodes, recorded and analysed             cli/runs.py
imcic tune     the gain-tuning procedure (tuning.py)                                     cli/runs.py
imcic sweep    a grid of configurations in-process on Dask: a table, a summary, maps     cli/sweep.py
imcic analyze  reports of recorded bags                                                  cli/bags.py
imcic animate  a recorded run as a video                                                 cli/bags.py
imcic replay   republish a bag at its recorded timing                                    cli/bags.py
imcic params   the parameter declarations, as a parameter file or tables                 here

Each command imports what it needs when it runs (rclpy, rosbags, matplotlib, numba), so that
`imcic --help` and the offline commands start without them.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from imcic_ros.cli import bags, runs, sweep
from imcic_ros.core.parameters import CONTROLLER_NODE, SIM_NODE, spec_table
from imcic_ros.core.profiles import PROFILES, profile_file
from imcic_ros.errors import ImcicError

__all__ = ["build_parser", "main", "parameter_file"]


def parameter_file(profile: str | None = None) -> str:
    """config/scenario.yaml (every parameter of both nodes at its default) or, with a profile
    name, config/PROFILE.yaml, in the `node_name: ros__parameters:` form that
    `--ros-args --params-file` loads."""
    return profile_file(profile)


def _cmd_params(args: argparse.Namespace) -> int:
    if args.markdown:
        for node in (SIM_NODE, CONTROLLER_NODE):
            print(f"### `{node}`\n\n{spec_table(node)}\n")
        return 0
    text = parameter_file(args.profile)
    if args.write:
        Path(args.write).write_text(text)
        print(f"wrote {args.write}")
    else:
        print(text, end="")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="imcic", description="IMC + TDE impedance control on a simulated 2-DOF arm against a stiff wall."
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    runs.add_parsers(sub)
    sweep.add_parsers(sub)
    bags.add_parsers(sub)
    p = sub.add_parser("params", help="print the parameters of both nodes (YAML parameter file or Markdown)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--write", metavar="FILE", help="write the YAML parameter file to FILE")
    g.add_argument("--markdown", action="store_true", help="print Markdown tables with units and ranges")
    p.add_argument("--profile", choices=tuple(PROFILES), help="the values of a named profile (default: the defaults)")
    p.set_defaults(func=_cmd_params)
    return parser


def take_sigint() -> None:
    """Let SIGINT stop this process (KeyboardInterrupt) even where it started with SIGINT
    ignored: a background job of a non-interactive shell (`imcic replay BAG &` in a script, a
    CI step) inherits SIG_IGN, which Python keeps, so `kill -INT PID` would do nothing. The
    ROS 2 tools install their handler whatever they inherit; imcic does the same."""
    if threading.current_thread() is threading.main_thread() and signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)


def main(argv: Sequence[str] | None = None) -> int:
    take_sigint()
    args: Any = build_parser().parse_args(argv)
    try:
        return int(args.func(args))
    except ImcicError as err:
        print(f"imcic {args.command}: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
