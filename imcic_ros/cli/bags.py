"""`imcic analyze`, `imcic animate` and `imcic replay`: what is done with recorded bags."""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from imcic_ros.cli.common import progress

__all__ = ["BAR_FORMAT", "add_parsers"]

#: The progress bar of `imcic replay`, over sim time.
BAR_FORMAT = "{desc}: {percentage:3.0f}%|{bar}| {n:.2f}/{total:.2f} s sim [{elapsed}<{remaining}]"


def _cmd_analyze(args: argparse.Namespace) -> int:
    import json

    from imcic_ros.analysis.tables import bag_table
    from imcic_ros.bags import analyze
    from imcic_ros.bags.arm_analyze import analyze_arm_segments
    from imcic_ros.bags.arm_reader import is_arm_bag

    results: list[Any] = []
    arm_parts: list[Any] = []  # the reports of URDF arms' runs with their segments (bags.arm_analyze)
    for bag in args.bags:
        if is_arm_bag(bag, args.namespace):
            arm_parts.extend(analyze_arm_segments(bag, args.namespace))
            continue
        # The plots need every sample in memory; the reports alone are read block by block.
        parts: list[Any]
        if args.plots:
            parts = analyze.analyze_segments(bag, args.contact_threshold, args.namespace)
        else:
            parts = [(r, None) for r in analyze.analyze_bag(bag, args.contact_threshold, args.namespace)]
        for note in {n for r, _ in parts for n in r.notes or ()}:
            print(f"imcic analyze: {note}", file=sys.stderr)
        results.extend(parts)
    arms = [r for r, _ in arm_parts]
    for note in {n for r in arms for n in r.notes}:
        print(f"imcic analyze: {note}", file=sys.stderr)
    reports = [r for r, _ in results]
    if args.json:
        print(json.dumps({"runs": [r.to_json() for r in reports] + [r.to_json() for r in arms]}, indent=2))
    else:
        if reports:
            print(bag_table(reports))
        for r in arms:
            print(r.describe())
    if args.plots:
        from imcic_ros.analysis.plots import run_figures
        from imcic_ros.paper.robot_figures import bag_figures

        # The planar figures as ever; none when every bag is a URDF arm's.
        written = list(run_figures(Path(args.plots), results).values()) if results or not arm_parts else []
        written += bag_figures(Path(args.plots), arm_parts)
        print(f"wrote {', '.join(str(p) for p in written)}", file=sys.stderr)
    return 0


def _cmd_animate(args: argparse.Namespace) -> int:
    from imcic_ros.analysis.animate import ArmDrawing, animate
    from imcic_ros.bags import read_recording, segments
    from imcic_ros.bags.arm_analyze import animate_arm_bag
    from imcic_ros.bags.arm_reader import is_arm_bag
    from imcic_ros.bags.timeline import run_name
    from imcic_ros.core.impedance import Impedance

    if is_arm_bag(args.bag, args.namespace):
        update, close = progress("animate", not args.quiet, unit="frame")
        try:
            out = animate_arm_bag(args.bag, Path(args.out), args.frame_period, args.namespace, update)
        finally:
            close()
        print(f"wrote {out}", file=sys.stderr)
        return 0
    rec = read_recording(args.bag, namespace=args.namespace)
    _, _, ctl, sim = segments(rec)[0]
    impedance = Impedance(ctl["impedance.mass"], ctl["impedance.damping"], ctl["impedance.stiffness"])
    drawing = ArmDrawing(tuple(sim["arm.link_lengths"]), float(sim["wall.y"]))
    title = f"{run_name(rec.path)}: {ctl['law']}, payload {sim['payload_mass']:g} kg"
    update, close = progress("animate", not args.quiet, unit="frame")
    try:
        out = animate(rec.samples, rec.q, impedance, drawing, Path(args.out), args.frame_period, title, update)
    finally:
        close()
    print(f"wrote {out}", file=sys.stderr)
    return 0


def _cmd_replay(args: argparse.Namespace) -> int:
    """`imcic replay`: replay() with a progress bar (again and again with --loop), then what
    was published. SIGTERM stops it as cleanly as SIGINT (signals reach the main thread only)."""
    from imcic_ros.experiment.processes import sigterm_as_interrupt
    from imcic_ros.nodes.replay_node import replay

    if args.clock_hz is not None:
        print(
            "imcic replay: the clock goes out with every message (1 kHz of sim time), not at a rate of its own: "
            f"--clock {args.clock_hz:g} is taken as --clock",
            file=sys.stderr,
        )
    update: Callable[[float, float], None] | None = None
    bar: Any = None
    if not args.quiet:
        from tqdm import tqdm

        def update(t: float, total: float) -> None:
            nonlocal bar
            if bar is None:  # created at the first report, so that an error comes without a bar
                bar = tqdm(total=total, desc="replay", file=sys.stderr, bar_format=BAR_FORMAT)
            bar.total, bar.n = total, t
            bar.refresh()

    start = time.monotonic()
    counts: dict[str, int] = {}
    passes = 0
    try:
        with sigterm_as_interrupt():
            while True:
                got = replay(
                    Path(args.bag),
                    rate=args.rate,
                    start=args.start,
                    topics=args.topics,
                    clock=not args.no_clock,
                    progress=update,
                    wait_for_subscribers=args.wait_for_subscribers,
                )
                passes += 1
                for topic, n in got.items():
                    counts[topic] = counts.get(topic, 0) + n
                if not args.loop:
                    break
                if bar is not None:
                    bar.reset()
    except KeyboardInterrupt:
        if not args.loop:
            raise
    finally:
        if bar is not None:
            bar.close()
    elapsed = time.monotonic() - start
    for topic, n in sorted(counts.items()):
        print(f"{n:9d}  {topic}")
    print(
        f"published {sum(counts.values())} messages on {len(counts)} topics in {elapsed:.1f} s "
        f"(rate {args.rate:g}, {passes} pass{'es' if passes != 1 else ''})"
    )
    return 0


def add_parsers(sub: Any) -> None:
    """`imcic analyze`, `imcic animate`, `imcic replay`."""
    p = sub.add_parser("analyze", help="σ and the report figures of recorded runs, from their bags alone")
    p.add_argument("bags", nargs="+", metavar="BAG", help="rosbag2 bag folders (a killed recording is recovered)")
    p.add_argument("--json", action="store_true", help="print {'runs': [...]} (one object per segment) as JSON")
    p.add_argument(
        "--plots",
        metavar="DIR",
        help="write paths.png, force.png and sigma.png of the planar arm's runs into DIR, and ROBOT_fig7_paths.png, "
        "ROBOT_fig8_force.png and ROBOT_fig9_sigma.png of a URDF arm's (holds every sample in memory, ~0.7 MB per "
        "s of sim time; without it the memory does not grow with the run)",
    )
    p.add_argument(
        "--contact-threshold",
        type=float,
        default=None,
        metavar="N",
        help="F_e,y above this is contact (default: 5 x noise.force + sensors.force_resolution of the "
        "recorded simulator, 0 N for ideal sensors)",
    )
    p.add_argument(
        "--namespace",
        default=None,
        metavar="NS",
        help="the namespace of the run to read, e.g. /arm2 or / (default: the one namespace that holds the run "
        "topics; a bag with runs under several needs it)",
    )
    p.set_defaults(func=_cmd_analyze)

    p = sub.add_parser("animate", help="a recorded run as a video: arm, wall, force arrow and |σ| (GIF or MP4)")
    p.add_argument("bag", metavar="BAG", help="a rosbag2 bag folder (a killed recording is recovered)")
    p.add_argument("--out", required=True, metavar="FILE", help="the video to write: FILE.gif or FILE.mp4")
    p.add_argument(
        "--frame-period", type=float, default=0.02, metavar="S", help="sim time between frames, s (default 0.02)"
    )
    p.add_argument("--namespace", default=None, help="the run's namespace, if the bag holds runs of several")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_animate)

    p = sub.add_parser(
        "replay",
        help="republish a recorded run at its recorded timing (like ros2 bag play --clock)",
        description=(
            "Republish the topics of a recorded rosbag2 bag at their recorded sim timing, with the names and "
            "QoS recorded (a run recorded under /arm2 goes out on /arm2/...), as node imcic_replay, so that "
            "other ROS 2 tools can be pointed at a recorded run. The clock is published too (/clock, or "
            "/arm2/clock for a run under /arm2): the recorded one, or one from each message's log time. SIGINT or "
            "SIGTERM stops it; at the end it waits up to 5 s for reliable subscribers to acknowledge the "
            "last messages. `ros2 bag play`'s spellings work too: -r/--rate, --start-offset, --clock, "
            "-l/--loop, --topics."
        ),
    )
    p.add_argument("bag", metavar="BAG", help="the bag folder (metadata.yaml + .mcap)")
    p.add_argument("-r", "--rate", type=float, default=1.0, help="speed factor, > 0 (default: 1, recorded speed)")
    p.add_argument(
        "--start",
        "--start-offset",
        dest="start",
        type=float,
        default=0.0,
        metavar="S",
        help="skip the first S s of sim time (default: 0)",
    )
    p.add_argument("--topics", nargs="+", metavar="T", help="publish only these topics (default: all)")
    clock = p.add_mutually_exclusive_group()
    clock.add_argument(
        "--clock",
        dest="clock_hz",
        nargs="?",
        type=float,
        const=None,
        default=None,
        metavar="HZ",
        help="publish the clock (the default here; ros2 bag play's HZ is not needed: it goes with every message)",
    )
    clock.add_argument(
        "--no-clock", action="store_true", help="publish no clock (neither the recorded nor a generated)"
    )
    p.add_argument("-l", "--loop", action="store_true", help="replay again and again until stopped")
    p.add_argument(
        "--wait-for-subscribers",
        type=float,
        default=0.0,
        metavar="S",
        help=(
            "before the first message, wait up to S s until every topic has a subscriber, or 0.5 s after the "
            "first subscriber appeared (default: 0, start at once)"
        ),
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_replay)
