"""What a run records and how the recording is checked: the recorder's topics, the readers of
the controller's answers that a run waits for, and the check that the closed bag holds every
state of the run.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from imcic_ros.core.parameters import RECORDER_NODE
from imcic_ros.core.safety import Breach
from imcic_ros.errors import RunError
from imcic_ros.experiment.arguments import file_parameters
from imcic_ros.interface import COMMANDS, IMPEDANCE_ERROR, JOINT_STATES, RECORDED_TOPICS, REFERENCE, qualified

__all__ = ["check_bag", "controller_readers", "recorder_topics"]


def recorder_topics(params_file: Path | None) -> list[str]:
    """The topics the recorder of a run records: its `topics` in `params_file`, else the default."""
    given = file_parameters(params_file, RECORDER_NODE).get("topics") if params_file else None
    return [str(t) for t in given] if isinstance(given, list) else list(RECORDED_TOPICS)


def controller_readers(recorded: Sequence[str] | None, follow_clock: bool) -> int:
    """The controller's `wait_for_subscribers` in a run: the readers of its answers that the
    run starts, in all: the simulator's of the commands, the recorder's of those of the
    commands, the reference and σ among its topics `recorded` (None: no recorder), the
    runner's of the reference (`follow_clock`, Monitor). A topic named in another form than
    the recorder's own (an absolute name under a namespace) is not counted: too few readers
    only shorten the wait, too many would make it endless."""
    names = {t.lstrip("/") for t in recorded or ()}
    recorder = sum(1 for topic in (COMMANDS, REFERENCE, IMPEDANCE_ERROR) if topic in names)
    return 1 + recorder + (1 if follow_clock else 0)


def check_bag(
    bag: Path, stats: Mapping[str, Any], namespace: str, log: Path, controller_log: Path | None = None
) -> None:
    """RunError unless the closed bag holds every state the simulator published (steps + 1:
    t = 0 too) and, in lockstep, the controller's answer to each: a bag that lost messages
    (a recorder that fell further behind than the publishers' history) would give other
    figures than the run had. `log`: the recorder's log, named in the error. A controller
    whose guard stopped the law (its `controller_log` says so) answers no state after that:
    the error then says that, with the guard's reason, not that the recorder lost them."""
    import yaml

    try:
        info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    except (OSError, KeyError, TypeError, yaml.YAMLError) as err:
        raise RunError(f"the recorder left no finished bag at {bag} ({err}); see {log}") from err
    counts = {t["topic_metadata"]["name"]: int(t["message_count"]) for t in info["topics_with_message_count"]}
    wanted = {qualified(namespace, JOINT_STATES): int(stats["steps"]) + 1}
    if stats.get("mode") == "lockstep":
        wanted[qualified(namespace, REFERENCE)] = int(stats["steps"]) + 1
    short = {t: (counts.get(t, 0), n) for t, n in wanted.items() if counts.get(t, 0) < n}
    if short:
        text = ", ".join(f"{t}: {got} of {n}" for t, (got, n) in short.items())
        stop = _guard_stop(controller_log)
        if stop and qualified(namespace, JOINT_STATES) not in short:
            raise RunError(
                f"the controller's guard stopped the law during the run ({stop}): it answered no state after that "
                f"({text}); the bag {bag} holds the run; see {controller_log}"
            )
        raise RunError(f"the bag {bag} lost messages of the run ({text}); see {log}")


def _guard_stop(log: Path | None) -> str:
    """The controller's first guard stop in its `log` ("" if none, or no log)."""
    try:
        text = log.read_text(errors="replace") if log is not None else ""
    except OSError:
        return ""
    for line in text.splitlines():
        at = line.find(Breach.STOPPED_BY)
        if at >= 0 and "zero torque" in line:
            return line[at:].strip()
    return ""
