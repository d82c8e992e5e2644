"""`imcic`: the command-line tool.

imcic paper [--offline] [--profile P] [--out DIR] [--json FILE]  SCENARIO.md's experiments
imcic tune [--profile P] [--laws ...]            the gain-tuning procedure (tuning.py)
imcic params [--profile P] [--write FILE | --markdown]  the parameter declarations
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import yaml

from imcic_ros.core.parameters import CONTROLLER_NODE, SIM_NODE, spec_table
from imcic_ros.core.profiles import PROFILES, profile_file
from imcic_ros.errors import ImcicError

__all__ = ["main", "parameter_file"]


def _progress(desc: str, enabled: bool) -> tuple[Callable[[int, int], None], Callable[[], None]]:
    if not enabled:
        return (lambda i, n: None), (lambda: None)
    from tqdm import tqdm

    bar = tqdm(total=0, desc=desc, unit="run", file=sys.stderr)

    def update(i: int, n: int) -> None:
        bar.total = n
        bar.n = i
        bar.refresh()

    return update, bar.close


def parameter_file(profile: str | None = None) -> str:
    """config/scenario.yaml (every parameter of both nodes at its default) or, with a profile
    name, config/PROFILE.yaml, in the `node_name: ros__parameters:` form that
    `--ros-args --params-file` loads."""
    return profile_file(profile)


def _cmd_paper(args: argparse.Namespace) -> int:
    from imcic_ros.paper import experiments, markdown, run_offline, run_ros, write_json, write_results

    names = list(PROFILES) if args.profile == "all" else [args.profile]
    how = "offline" if args.offline else "ROS 2 nodes"
    reports: list[dict[str, Any]] = []
    for name in names:
        exps = experiments(args.laws, name)
        out = Path(args.out) / name
        start = time.perf_counter()
        update, close = _progress(f"paper, {name} profile ({how})", not args.quiet)
        try:
            results = run_offline(exps, jobs=args.jobs, progress=update) if args.offline else run_ros(exps, out, update)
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
    from imcic_ros.tuning import tune

    update, close = _progress(f"tune ({args.profile})", not args.quiet)
    table = tune(args.laws, profile=args.profile, jobs=args.jobs, progress=update)
    close()
    for law, result in table.items():
        print(f"## {law} under the {args.profile} profile  (J = RMS |σ| of the true state over the run, N; best first)")
        for cand, j in result.rows:
            print(f"  J = {j:9.4f}   {cand.label()}")
        for cand in result.rejected:
            print(f"  rejected (diverges or saturates with an exact model): {cand.label()}")
        best = result.best
        print(f"  best: {best[0].label() if best else 'none'}; {result.verdict()}\n")
    return 0


def bag_table(reports: Sequence[dict[str, Any]]) -> str:
    """The reports of recorded runs (their segments) side by side, as Markdown."""
    from imcic_ros.paper import _fmt

    rows = [
        "| run | law | payload kg | t s | max free deviation mm | impact force N | contact lost 6–15 s | "
        "σ free RMS x / y N | σ impact RMS x / y N | σ contact RMS x / y N |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in reports:
        s = r["sigma"]
        rows.append(
            f"| {r['name']} | {r['law']} | {r['payload_mass']:g} | {r['t_start']:.3f}–{r['t_end']:.3f} | "
            f"{_fmt(r['max_free_deviation_mm'])} | {_fmt(r['impact_force_n'])} | {_fmt(r['contact_lost_s'])} | "
            f"{_fmt(s['free']['rms'])} | {_fmt(s['impact']['rms'])} | {_fmt(s['contact']['rms'])} |"
        )
    return "\n".join(rows)


def _cmd_analyze(args: argparse.Namespace) -> int:
    import json

    from imcic_ros.bags.reader import analyze_segments

    results = []
    for bag in args.bags:
        parts = analyze_segments(bag, args.contact_threshold)
        for note in {n for r, _ in parts for n in r["notes"]}:
            print(f"imcic analyze: {note}", file=sys.stderr)
        results.extend(parts)
    reports = [r for r, _ in results]
    if args.json:
        print(json.dumps({"runs": reports}, indent=2))
    else:
        print(bag_table(reports))
    if args.plots:
        from imcic_ros.analysis.plots import run_figures

        written = run_figures(Path(args.plots), results)
        print(f"wrote {', '.join(str(p) for p in written.values())}", file=sys.stderr)
    return 0


def _assignment(text: str) -> tuple[str, str, Any]:
    """NODE:NAME=VALUE → (node, name, value); VALUE is YAML (6, 6.0, [1.0, 2.0], pb_ic)."""
    node, sep, rest = text.partition(":")
    name, eq, value = rest.partition("=")
    if not (sep and eq and node in ("controller", "sim") and name):
        raise argparse.ArgumentTypeError(f"expected controller:NAME=VALUE or sim:NAME=VALUE, got {text!r}")
    return node, name, yaml.safe_load(value)


def _timed_assignment(text: str) -> tuple[float, str, str, Any]:
    """T:NODE:NAME=VALUE, T in s of sim time."""
    t, _, rest = text.partition(":")
    try:
        return (float(t), *_assignment(rest))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected T:NODE:NAME=VALUE with T in s, got {text!r}") from None


def _cmd_run(args: argparse.Namespace) -> int:
    import json

    from imcic_ros.bags.reader import analyze_segments
    from imcic_ros.experiment import Change, run_experiment

    ctl: dict[str, Any] = {}
    sim: dict[str, Any] = {}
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
    )
    print(f"sim: {json.dumps(result.sim_stats)}", file=sys.stderr)
    if result.bag is None:
        return 0
    parts = analyze_segments(result.bag)
    reports = [r for r, _ in parts]
    print(json.dumps({"runs": reports}, indent=2) if args.json else bag_table(reports))
    print(f"bag: {result.bag}", file=sys.stderr)
    return 0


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
    laws = ("db_ic", "pb_ic", "im_ic", "imc_tde")

    p = sub.add_parser("paper", help="reproduce the paper's Section IV (SCENARIO.md experiments 1 and 2)")
    p.add_argument(
        "--offline",
        action="store_true",
        help="run in-process, without ROS (default: through the nodes, one bag per run in OUT/bags)",
    )
    p.add_argument(
        "--profile",
        choices=(*PROFILES, "all"),
        default="paper",
        help="the conditions (imcic_ros/profiles.py): paper (ideal sensors, the default), realistic, or all",
    )
    p.add_argument(
        "--out", default="results", help="results folder; each profile writes OUT/PROFILE (default: results)"
    )
    p.add_argument("--json", metavar="FILE", help="also write the {'runs': [...]} reports of every profile to FILE")
    p.add_argument("--laws", nargs="+", choices=laws, default=list(laws), help="laws to run (default: all four)")
    p.add_argument("--jobs", type=int, default=2, help="parallel processes (default: 2)")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_paper)

    p = sub.add_parser("run", help="one experiment through the ROS 2 nodes, recorded and analysed")
    p.add_argument("--out", required=True, help="run folder to create (bag in OUT/bag, logs in OUT/logs)")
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
        type=_timed_assignment,
        action="append",
        default=[],
        metavar="T:NODE:NAME=VALUE",
        help="a parameter change at sim time T through the parameter service, e.g. 10:controller:law=pb_ic",
    )
    p.add_argument("--params-file", metavar="FILE", help="a ROS parameter file for both nodes (see config/)")
    p.add_argument("--no-record", action="store_true", help="do not record a bag")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_run)

    p = sub.add_parser("tune", help="run the documented gain-tuning grid (imcic_ros/tuning.py)")
    p.add_argument("--laws", nargs="+", choices=("pb_ic", "im_ic", "imc_tde"), default=["pb_ic", "im_ic", "imc_tde"])
    p.add_argument("--profile", choices=tuple(PROFILES), default="paper", help="the conditions to tune under")
    p.add_argument("--jobs", type=int, default=2, help="parallel processes (default: 2)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_tune)

    p = sub.add_parser("analyze", help="σ and the report figures of recorded runs, from their bags alone")
    p.add_argument("bags", nargs="+", metavar="BAG", help="rosbag2 bag folders (a killed recording is recovered)")
    p.add_argument("--json", action="store_true", help="print {'runs': [...]} (one object per segment) as JSON")
    p.add_argument("--plots", metavar="DIR", help="write paths.png, force.png and sigma.png into DIR")
    p.add_argument(
        "--contact-threshold",
        type=float,
        default=None,
        metavar="N",
        help="F_e,y above this is contact (default: 5 x noise.force + sensors.force_resolution of the "
        "recorded simulator, 0 N for ideal sensors)",
    )
    p.set_defaults(func=_cmd_analyze)

    from imcic_ros.bags.replay import add_parser as add_replay_parser

    add_replay_parser(sub)

    p = sub.add_parser("params", help="print the parameters of both nodes (YAML parameter file or Markdown)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--write", metavar="FILE", help="write the YAML parameter file to FILE")
    g.add_argument("--markdown", action="store_true", help="print Markdown tables with units and ranges")
    p.add_argument("--profile", choices=tuple(PROFILES), help="the values of a named profile (default: the defaults)")
    p.set_defaults(func=_cmd_params)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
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
