"""A node's process, the `main` wrapper of ros2/examples: `run_node` (rclpy.init, spin, a clean
stop on SIGINT and SIGTERM, shut down), the signals noted for a node's own loop, and the
`--help` of a node executable."""

from __future__ import annotations

import contextlib
import gc
import signal
import sys
from collections.abc import Callable, Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any

from imcic_ros.core.parameters import ParamSpec
from imcic_ros.errors import ImcicError
from imcic_ros.nodes.dds import use_dds_profile
from imcic_ros.nodes.executor import make_executor, spin, spin_for
from imcic_ros.nodes.sim_clock import warn_if_clock_not_followed

__all__ = ["COMPANION_DRAIN_S", "NAMESPACE_HELP", "run_node", "signals_noted", "usage"]

#: After the driving node of a composition ends, how long its companions still spin, s.
COMPANION_DRAIN_S = 0.2

#: The namespace paragraph of every node's --help.
NAMESPACE_HELP = """\
Namespaces: topic names are relative, so `--ros-args -r __ns:=/arm2 -r /clock:=/arm2/clock`
moves this node under /arm2 (/arm2/joint_states, /arm2/effort_controller/commands, ...). The
clock needs its own remap: rclpy's time source listens on the absolute /clock, the simulator
publishes the namespace's clock. Give every node of a run the same two arguments, e.g.
`ros2 run imcic_ros sim_node --ros-args -r __ns:=/arm2 -r /clock:=/arm2/clock`, or move a whole
experiment with `run_experiment(..., namespace="/arm2")` / `imcic run --namespace /arm2`."""


def usage(doc: str, node: str, specs: Iterable[ParamSpec]) -> str:
    """`--help` of a node executable: its docstring, how to move it into a namespace, and its
    parameters."""
    lines = [doc.strip(), "", NAMESPACE_HELP, ""]
    lines.append(f"Parameters of {node} (--ros-args -p NAME:=VALUE, or --params-file FILE):")
    for s in specs:
        lines.append(f"  {s.name} = {s.default!r}  {s.description}; allowed: {s.range_text()}")
    return "\n".join(lines)


@contextlib.contextmanager
def signals_noted() -> Iterator[list[int]]:
    """Inside, SIGINT and SIGTERM are only noted: the list yielded gets each one's number,
    for the caller's loop to stop at; the previous handlers come back after."""
    noted: list[int] = []
    previous = {sig: signal.signal(sig, lambda n, _f: noted.append(n)) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield noted
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def run_node(
    factory: Callable[[], Any],
    args: Sequence[str] | None = None,
    help_text: str | None = None,
    own_signals: bool = False,
    companions: Callable[[], Sequence[Any]] | None = None,
) -> int:
    """rclpy.init → spin the node from `factory` → shut down, as ros2/examples do; SIGINT and
    SIGTERM end it cleanly (ExternalShutdownException) with exit code 0. `-h`/`--help` before
    any `--ros-args` prints `help_text` instead. With `own_signals` rclpy installs no signal
    handlers: the node's `run()` handles SIGINT and SIGTERM itself (the recorder, which
    first writes what it has received), or, for a node without `run()`, the spin loop here
    stops within SPIN_TIMEOUT_S of the signal. That stop is quiet: rclpy's own handler shuts
    the context down under a running callback, whose next publish then fails ("[FATAL]
    Exception in 'subscriptions' callback: ... publisher's context is invalid" and a
    traceback on every Ctrl-C of the controller).

    `companions`: other nodes of this process (a composition, `imcic_ros.composed`), made
    first; the node from `factory` then runs with them on its executor (`run(executor)`), and
    after it ends they get COMPANION_DRAIN_S to handle what is still arriving (the
    controller's answer to the last state, the recorder's intake of it) before every node is
    closed and destroyed."""
    argv = list(sys.argv if args is None else args)
    own = argv[1 : argv.index("--ros-args")] if "--ros-args" in argv else argv[1:]
    if help_text is not None and ("-h" in own or "--help" in own):
        print(help_text)
        return 0

    import rclpy
    from rclpy.exceptions import ParameterException
    from rclpy.executors import ExternalShutdownException
    from rclpy.impl.implementation_singleton import rclpy_implementation

    RCLError = rclpy_implementation.RCLError  # rclpy exports no name for it

    use_dds_profile()
    # From here on SIGINT and SIGTERM are a KeyboardInterrupt, which ends the node cleanly
    # below; the node's run() notes them instead while it runs (own_signals).
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, signal.default_int_handler)
    node = None
    others: list[Any] = []
    try:
        # Inside the try: a Ctrl-C in rclpy.init still shuts the context down (finally).
        if own_signals:
            from rclpy.signals import SignalHandlerOptions

            rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
        else:
            rclpy.init(args=argv)
        if companions is not None:
            others = list(companions())
        node = factory()
        for n in (*others, node):
            warn_if_clock_not_followed(n)
        # Everything built so far lives for the whole run: keep it out of the collector's
        # scans, so that a full collection in the 1 kHz loop stays short.
        gc.collect()
        gc.freeze()
        run = getattr(node, "run", None)
        if others:
            executor = make_executor(node.context)
            for n in others:
                executor.add_node(n)
            try:
                node.run(executor)
                if rclpy.ok(context=node.context):
                    spin_for(executor, COMPANION_DRAIN_S)
            finally:
                for n in others:
                    executor.remove_node(n)
                executor.shutdown()
        elif run is not None:
            run()
        else:
            executor = make_executor(node.context)
            executor.add_node(node)
            try:
                with contextlib.ExitStack() as stack:
                    signals = stack.enter_context(signals_noted()) if own_signals else []
                    spin(executor, node.context, signals)
            finally:
                executor.remove_node(node)
                executor.shutdown()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RCLError:
        # SIGINT/SIGTERM shut the context down while the node was inside a call (a publish in
        # the simulator's loop raises "publisher's context is invalid"): a clean stop as well.
        if node is None or node.context.ok():
            raise
    except (ImcicError, ParameterException) as err:
        # A parameter that cannot be (a refused value, `duration:=10` for a double): the
        # reason, not a traceback.
        print(f"{Path(sys.argv[0]).name}: {err}", file=sys.stderr)
        return 2
    finally:
        for n in (*others, *([node] if node is not None else [])):
            close = getattr(n, "close", None)
            if close is not None:
                close()
            n.destroy_node()
        rclpy.try_shutdown()
    return 0
