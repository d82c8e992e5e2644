"""A node's parameter services on a thread of their own, off its control path.

rclpy serves `~/set_parameters` and its siblings on the node's executor, the one thread that
also answers the states: a parameter check that takes 10 ms (the TDE stability analysis of a new
impedance) would hold ten commands back. The nodes spin rclpy's EventsExecutor, which runs one
callback at a time and takes no coroutine services, so the services move instead: a hidden node
(`_NAME_parameters`, in the node's namespace, free of the command line's remappings) serves
them under the node's own names (`/NS/NAME/set_parameters`, ...) on an executor of its own, in a
thread of its own, and they act on the node's parameters, as rclpy's own services do. The
graph still shows the node by its name, `ros2 param` and rqt find its services by those names,
and /parameter_events still comes from the node.

Python runs one thread at a time: while the parameter thread runs Python, the control thread
waits for the interpreter at most `sys.getswitchinterval()`, which is set to SWITCH_INTERVAL_S
(Python's default is 5 ms). So the thread runs little of it: the slow part of a check (~20 ms)
is done by a worker process (nodes/parameter_checks.py) while this thread waits without the
interpreter, and what is left of a set here is ~2 ms of Python, in slices of 0.2 ms.
The node's own `~/tare` is served here too: it sets `ft.offset`, a parameter set.
"""

from __future__ import annotations

import functools
import sys
import threading
from collections.abc import Callable
from typing import Any, TypeVar

from imcic_ros.nodes.executor import make_executor, spin_for

__all__ = ["PARAMETER_SPIN_S", "SWITCH_INTERVAL_S", "ParameterThread", "locked", "locked_call"]

T = TypeVar("T")

#: The longest the control thread waits for the interpreter while the other thread computes, s.
SWITCH_INTERVAL_S = 2e-4
#: Longest wait of the parameter thread's executor, s: how long `close` may wait for it (an
#: idle wake-up costs ~0.2 ms of the interpreter: kept rarer than the control loop's 10 ms).
PARAMETER_SPIN_S = 0.1


def locked_call(lock: Any, function: Callable[..., T], *args: Any) -> T:
    """`function(*args)` holding `lock`."""
    with lock:
        return function(*args)


def locked(method: Callable[..., T]) -> Callable[..., T]:
    """A method that runs holding its object's `lock` (the node's, shared with the other thread)."""

    @functools.wraps(method)
    def run(self: Any, *args: Any) -> T:
        with self.lock:
            return method(self, *args)

    return run


class _ServedBy:
    """`node` as rclpy's ParameterService sees it, with its services created on `server`."""

    def __init__(self, node: Any, server: Any) -> None:
        self._node, self._server = node, server

    def create_service(self, *args: Any, **kwargs: Any) -> Any:
        return self._server.create_service(*args, **kwargs)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._node, name)


class ParameterThread:
    """Serve `node`'s parameter services (a node made with start_parameter_services=False) from
    a thread of its own until `close`."""

    def __init__(self, node: Any) -> None:
        import rclpy
        from rclpy.parameter_service import ParameterService

        self._context = node.context
        self._name = node.get_fully_qualified_name()
        self._server = rclpy.create_node(
            f"_{node.get_name()}_parameters",
            namespace=node.get_namespace(),
            context=node.context,
            use_global_arguments=False,  # a `__node:=` remapping names the node, not this one
            start_parameter_services=False,
            enable_rosout=False,
        )
        self._proxy = _ServedBy(node, self._server)  # ParameterService keeps only a weak reference
        self._service = ParameterService(self._proxy)
        self._executor = make_executor(node.context)
        self._executor.add_node(self._server)
        self._stop = threading.Event()
        sys.setswitchinterval(min(sys.getswitchinterval(), SWITCH_INTERVAL_S))
        self._thread = threading.Thread(target=self._spin, name=f"{node.get_name()} parameters", daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        import rclpy

        while not self._stop.is_set() and rclpy.ok(context=self._context):
            spin_for(self._executor, PARAMETER_SPIN_S)

    def create_service(self, srv_type: Any, name: str, callback: Callable[[Any, Any], Any]) -> Any:
        """A service of the node's, `~/name`, served from this thread."""
        return self._server.create_service(srv_type, f"{self._name}/{name}", callback)

    def close(self) -> None:
        """Stop serving: the thread ends within one spin timeout, then the server node goes."""
        self._stop.set()
        if threading.current_thread() is not self._thread:
            self._thread.join(timeout=2.0)
        self._executor.remove_node(self._server)
        self._server.destroy_node()
