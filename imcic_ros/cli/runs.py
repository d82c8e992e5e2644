"""`imcic paper`, `imcic run` and `imcic tune`: experiments in-process and through the nodes."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

import yaml

from imcic_ros.cli.common import progress
from imcic_ros.core.laws import LAWS
from imcic_ros.core.profiles import EXPERIMENT_PROFILES

__all__ = ["add_parsers", "timed_assignment"]


def _cmd_robot(args: argparse.Namespace) -> int:
    from imcic_ros.paper.robots import ROBOT_RUNS, ROBOTS, robot_markdown, run_robot, write_robot_results

    if args.robot not in ROBOTS:
        print(f"imcic paper: --robot {args.robot!r} is not a robot with a task; known: {', '.join(ROBOTS)}",
              file=sys.stderr)
        return 2
    start = time.perf_counter()
    update, close = progress(f"paper on the {args.robot} (in-process)", not args.quiet)
    try:
        update(0, len(ROBOT_RUNS) * len(args.laws))
        results = run_robot(args.robot, args.urdf_dir, update, laws=args.laws, jobs=args.jobs)
    finally:
        close()
    written = write_robot_results(Path(args.out) / args.robot, args.robot, results, plots=not args.no_plots)
    print(robot_markdown(args.robot, results))
    elapsed = time.perf_counter() - start
    print(f"\n{len(results)} runs in {elapsed:.1f} s (in-process); wrote {', '.join(map(str, written))}\n")
    return 0


def _cmd_paper(args: argparse.Namespace) -> int:
    from imcic_ros.analysis import Report
    from imcic_ros.paper import experiments, markdown, run_offline, run_ros, write_json, write_results

    if args.robot is not None:
        return _cmd_robot(args)

    names = list(EXPERIMENT_PROFILES) if args.profile == "all" else [args.profile]
    how = "offline" if args.offline else "ROS 2 nodes"
    reports: list[Report] = []
    for name in names:
        exps = experiments(args.laws, name)
        out = Path(args.out) / name
        start = time.perf_counter()
        update, close = progress(f"paper, {name} profile ({how})", not args.quiet)
        try:
            if args.offline:
                results = run_offline(exps, jobs=args.jobs, progress=update)
            else:
                results = run_ros(exps, out, update, jobs=args.jobs, composed=not args.separate_processes)
        finally:
            close()
        written = write_results(out, results, plots=not args.no_plots)
        elapsed = time.perf_counter() - start
        print(markdown([r for r, _ in results]))
        print(
            f"\n{len(results)} runs in {elapsed:.1f} s ({how}); wrote {', '.join(sorted(map(str, written.values())))}\n"
        )
        reports.extend(r for r, _ in results)
    if args.json:
        print(f"wrote {write_json(Path(args.json), reports)}")
    return 0


def _cmd_tune(args: argparse.Namespace) -> int:
    from imcic_ros.tuning import tune, tune_robot

    if args.robot is not None:
        from imcic_ros.paper.robots import ROBOTS

        if args.robot not in ROBOTS:
            print(f"imcic tune: --robot {args.robot!r} is not a robot with a task; known: {', '.join(ROBOTS)}",
                  file=sys.stderr)
            return 2
    update, close = progress(f"tune ({args.robot or args.profile})", not args.quiet)
    if args.robot is not None:
        table = tune_robot(args.robot, jobs=args.jobs, progress=update)
        where = f"on the {args.robot}, in process, the model 10 % light"
    else:
        table = tune(args.laws, profile=args.profile, jobs=args.jobs, progress=update)
        where = f"under the {args.profile} profile"
    close()
    for law, result in table.items():
        print(f"## {law} {where}  (J = RMS |σ| of the true state over the run, N; best first)")
        for cand, j in result.rows:
            print(f"  J = {j:9.4f}   {cand.label()}")
        for cand in result.rejected:
            print(f"  rejected (diverges or saturates with an exact model): {cand.label()}")
        best = result.best
        print(f"  best: {best[0].label() if best else 'none'}; {result.verdict()}\n")
    return 0


def _assignment(text: str) -> tuple[str, str, Any]:
    """NODE:NAME=VALUE → (node, name, value); VALUE is YAML (6, 6.0, [1.0, 2.0], pb_ic)."""
    node, sep, rest = text.partition(":")
    name, eq, value = rest.partition("=")
    if not (sep and eq and node in ("controller", "sim") and name):
        raise argparse.ArgumentTypeError(f"expected controller:NAME=VALUE or sim:NAME=VALUE, got {text!r}")
    return node, name, yaml.safe_load(value)


def timed_assignment(text: str) -> tuple[float, str, str, Any]:
    """T:NODE:NAME=VALUE, T in s of sim time."""
    t, _, rest = text.partition(":")
    try:
        return (float(t), *_assignment(rest))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected T:NODE:NAME=VALUE with T in s, got {text!r}") from None


def _cmd_run(args: argparse.Namespace) -> int:
    import json

    from imcic_ros.analysis.tables import bag_table
    from imcic_ros.bags import analyze_bag
    from imcic_ros.bags.arm_analyze import analyze_arm_bag
    from imcic_ros.bags.arm_reader import is_arm_bag
    from imcic_ros.experiment import Change, run_experiment, user_domain_id

    ctl: dict[str, Any] = {}
    sim: dict[str, Any] = {}
    if args.robot:  # a URDF arm's task (core/robot/tasks.py), both nodes set up as in process
        from imcic_ros.core.robot.tasks import default_urdf_dir, robot_task
        from imcic_ros.sim.urdf.task_realtime import nodes_values
        from imcic_ros.sim.urdf.task_run import TaskRunSettings

        settings = TaskRunSettings(law=args.law or "imc_tde", payload_mass=args.payload or 0.0)
        ctl, sim = nodes_values(robot_task(args.robot), args.urdf_dir or default_urdf_dir(), settings)
        if args.params_file:  # the file's values over the task's, --set over both
            from imcic_ros.experiment.arguments import file_parameters
            from imcic_ros.interface import CONTROLLER_NODE, SIM_NODE

            for values, node in ((ctl, CONTROLLER_NODE), (sim, SIM_NODE)):
                for name in file_parameters(Path(args.params_file), node):
                    values.pop(name, None)
    if args.law:
        ctl["law"] = args.law
    if args.payload is not None:
        sim["payload_mass"] = args.payload
    if args.duration is not None:
        sim["duration"] = args.duration
    for node, name, value in args.set:
        (ctl if node == "controller" else sim)[name] = value
    changes = [Change(t, node, {name: value}) for t, node, name, value in args.at]
    result = run_experiment(
        Path(args.out),
        controller=ctl,
        sim=sim,
        changes=changes,
        params_file=Path(args.params_file) if args.params_file else None,
        record=not args.no_record,
        progress=not args.quiet,
        namespace=args.namespace,
        domain_id=args.domain_id if args.domain_id is not None else user_domain_id(),
    )
    print(f"sim: {json.dumps(result.sim_stats)}", file=sys.stderr)
    if result.bag is None:
        return 0
    if is_arm_bag(result.bag, result.namespace):  # a URDF arm's run (bags.arm_analyze)
        arms = analyze_arm_bag(result.bag, result.namespace)
        print(json.dumps({"runs": [r.to_json() for r in arms]}, indent=2) if args.json
              else "\n".join(r.describe() for r in arms))
    else:
        # Streamed (no samples are kept: memory flat however long the run, bench_analyze_memory).
        reports = analyze_bag(result.bag, namespace=result.namespace)
        print(json.dumps({"runs": [r.to_json() for r in reports]}, indent=2) if args.json else bag_table(reports))
    print(f"bag: {result.bag}", file=sys.stderr)
    return 0


def add_parsers(sub: Any) -> None:
    """`imcic paper`, `imcic run`, `imcic tune`."""
    laws = tuple(LAWS)

    p = sub.add_parser("paper", help="reproduce the paper's Section IV (docs/scenario.md experiments 1 and 2)")
    p.add_argument(
        "--offline",
        action="store_true",
        help="run in-process, without ROS (default: through the nodes, one bag per run in OUT/bags)",
    )
    p.add_argument(
        "--profile",
        choices=(*EXPERIMENT_PROFILES, "all"),
        default="paper",
        help="the conditions (imcic_ros/core/profiles.py): paper (ideal sensors, the default), realistic, or all",
    )
    p.add_argument(
        "--out", default="results", help="results folder; each profile writes OUT/PROFILE (default: results)"
    )
    p.add_argument("--json", metavar="FILE", help="also write the {'runs': [...]} reports of every profile to FILE")
    p.add_argument("--laws", nargs="+", choices=laws, default=list(laws), help="laws to run (default: all)")
    p.add_argument(
        "--jobs",
        type=int,
        default=2,
        help="parallel processes (default: 2); through the nodes, sessions side by side, each on a domain of its own; "
        "with --robot, the in-process runs",
    )
    p.add_argument(
        "--separate-processes",
        action="store_true",
        help="through the nodes: sim_node, controller_node and recorder_node as three processes per session "
        "(default: composed_nodes, the three in one process; the runs are the same to the bit)",
    )
    p.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument(
        "--robot",
        help="experiment 1 on this URDF arm instead, in-process: a robot of imcic_ros/core/robot/tasks.py "
        "(each of --laws against a table; OUT/ROBOT/robot.json, robot.md and Figs. 7-9)",
    )
    p.add_argument("--urdf-dir", help="with --robot: the folder of the robots' URDFs (default: the installed ones)")
    p.set_defaults(func=_cmd_paper)

    p = sub.add_parser("run", help="one experiment through the ROS 2 nodes, recorded and analysed")
    p.add_argument("--out", required=True, help="run folder to create (bag in OUT/bag, logs in OUT/logs)")
    p.add_argument(
        "--robot",
        help="a URDF arm's task instead of the paper's arm: a robot of imcic_ros/core/robot/tasks.py (panda, ur5), "
        "both nodes set up as imcic paper --robot runs it in process (--set and --params-file override)",
    )
    p.add_argument("--urdf-dir", help="with --robot: the folder of the robots' URDFs (default: the installed ones)")
    p.add_argument("--law", choices=laws, help="the controller's law (default: its parameter default)")
    p.add_argument("--payload", type=float, metavar="KG", help="payload_mass from the start, kg")
    p.add_argument("--duration", type=float, metavar="S", help="sim time to run, s (default 20)")
    p.add_argument(
        "--set",
        type=_assignment,
        action="append",
        default=[],
        metavar="NODE:NAME=VALUE",
        help="a parameter at start-up, e.g. controller:tde.mbar=[2.0, 2.0] or sim:wall.stiffness=1e4",
    )
    p.add_argument(
        "--at",
        type=timed_assignment,
        action="append",
        default=[],
        metavar="T:NODE:NAME=VALUE",
        help="a parameter change at sim time T through the parameter service, e.g. 10:controller:law=pb_ic",
    )
    p.add_argument("--params-file", metavar="FILE", help="a ROS parameter file for both nodes (see config/)")
    p.add_argument("--no-record", action="store_true", help="do not record a bag")
    p.add_argument(
        "--domain-id",
        type=int,
        metavar="ID",
        help="the ROS_DOMAIN_ID to run on (default: $ROS_DOMAIN_ID if set, else a free one, reserved)",
    )
    p.add_argument(
        "--namespace",
        default="",
        metavar="NS",
        help="run every node under the namespace NS, e.g. /arm2 (its topics /arm2/joint_states ..., its clock "
        "/arm2/clock), so that several runs can share a ROS domain (default: the root)",
    )
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_run)

    p = sub.add_parser("tune", help="run the documented gain-tuning grid (imcic_ros/tuning.py)")
    p.add_argument(
        "--laws", nargs="+", choices=laws, help="laws to tune (default: every law with a grid in imcic_ros/tuning.py)"
    )
    p.add_argument("--profile", choices=EXPERIMENT_PROFILES, default="paper", help="the conditions to tune under")
    p.add_argument("--robot", help="tune the proposed law's M-bar and null-space posture on a URDF arm's task "
                   "(panda, ur5), in process, instead of the planar laws")
    p.add_argument("--jobs", type=int, default=2, help="parallel processes (default: 2)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_tune)
