"""A node's `~/set_parameters` and `~/set_parameters_atomically`, answered without holding
its control loop.

rclpy answers a parameter service inside one executor callback: the node's parameter callback
runs the whole check there, and a check that computes for 5 ms (the TDE stability analysis of
a new impedance on two axes) holds five commands back. The nodes spin rclpy's EventsExecutor,
which runs one callback at a time and takes no coroutine services, and a second Python thread
would take the interpreter from the control loop for as long as it computes. So the two set services are
taken over here, on the node's own executor and in its one thread:

1. a timer (POLL_S, steady clock) takes the waiting requests from the services, which the
   executor does not serve;
2. each request then goes its way in slices, one slice right after a command has gone out
   (`after_command`: the most time until the next state comes; after a late step, LATE_SHARE
   of a period or more after its state came, the slice waits for a later command), or at the
   timer while no commands go out (STEPS_GONE_S): it is handed to the check worker
   (nodes/parameter_checks.py), which computes the slow part of its check in another process;
   the worker's answer is absorbed when it has come (or after ANSWER_TIMEOUT_S, or at once
   with no worker); the node checks the set, now finding the slow results kept, in the
   stages of its check (core/prepared.py), one per slice, and keeps the settings it gives
   (`prepare`); and it is applied with the node's own
   `set_parameters_atomically`, as rclpy's ParameterService applies it: the node's callback
   decides (it finds the prepared settings, or checks again if anything changed meanwhile)
   and /parameter_events is published as always; its response goes in the next slice.
   Requests are answered in the order they came.

So a set holds the control loop only for slices of a fraction of a period, each between two
steps, and never for the slow part of its check.

The other parameter services (get, list, describe, get_types) stay rclpy's own: they read.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

from rcl_interfaces.msg import SetParametersResult
from rcl_interfaces.srv import SetParameters, SetParametersAtomically
from rclpy.clock import Clock as RosClock
from rclpy.clock import ClockType
from rclpy.exceptions import InvalidHandle, ParameterNotDeclaredException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.parameter import Parameter
from rclpy.parameter_service import ParameterService
from rclpy.qos import qos_profile_parameters
from rclpy.service import Service
from rclpy.type_support import check_is_valid_srv_type

from imcic_ros.nodes.parameter_checks import ANSWER_TIMEOUT_S, CheckWorker
from imcic_ros.nodes.ros_parameters import to_python

__all__ = ["LATE_SHARE", "MAX_DEFERRED", "POLL_S", "STEPS_GONE_S", "DeferredParameterSets", "controller_parameter_sets"]

#: How often the timer looks for requests, s (a few µs when there are none).
POLL_S = 0.002
#: With no command for this long (inactive, no states), the timer does the work itself, s.
STEPS_GONE_S = 0.005
#: A step is late when its command goes out after this share of a period from its state's
#: arrival; a slice after it waits for a later command (the next state may be waiting already).
LATE_SHARE = 0.6
#: The most slices put off in a row by late steps: a loop that is always late still answers.
MAX_DEFERRED = 50
_CHECKED = object()  # the end of a check's stages
_SERVICE_NAMES = {SetParameters: "set_parameters", SetParametersAtomically: "set_parameters_atomically"}


@dataclass
class _Request:
    service: Any
    request: Any
    header: Any
    phase: int = 0  # 0 taken, 1 with the worker, 2 its part done (the node's check), 3 checked, 4 applied
    params: list[Parameter] = field(default_factory=list)
    stages: Iterator[None] | None = None  # the node's check, one stage per slice
    response: Any = None  # phase 4: applied, its response to send
    ticket: int = 0
    deadline: float = 0.0  # time.monotonic(): the node checks it alone from then on


class DeferredParameterSets:
    """Serve `node`'s parameter services (a node made with start_parameter_services=False):
    the four that read as rclpy does, the two set services as the module's text says.
    `relevant(name)` says which parameters the worker checks (the others it would refuse as
    unknown); `values()` is what they are now;
    `prepare(params)` checks a set in stages (core/prepared.py), one per slice, before it is
    applied, so that the node's callback then only switches to its settings. The node calls
    `after_command` after each command."""

    def __init__(
        self,
        node: Any,
        worker: CheckWorker | None,
        relevant: Callable[[str], bool],
        values: Callable[[], Any],
        prepare: Callable[[list[Parameter]], Iterable[None]] = lambda params: (),
    ) -> None:
        self._node, self._worker, self._relevant, self._values = node, worker, relevant, values
        self._prepare = prepare
        self._pending: deque[_Request] = deque()
        self._services: list[Any] = []  # rclpy Services of the two set types
        self._stepped = -1.0  # time.monotonic() of the last `after_command`
        self._slices = 0  # slices done, for the step marks
        self._deferred = 0  # slices put off in a row by late steps
        # rclpy's ParameterService makes the four reading services; the two set services are
        # made here, once: replacing services that rclpy had made would lose the requests that a
        # client sent to them in between (a client that saw them ready before they went).
        if any(srv.srv_name.endswith("/set_parameters") for srv in node.services):
            raise RuntimeError("DeferredParameterSets needs a node made with start_parameter_services=False")
        self._reading = _Reading(node)  # ParameterService keeps only a weak reference to it
        ParameterService(self._reading)
        base = node.get_name()
        for srv_type in (SetParameters, SetParametersAtomically):
            full = f"{base}/{_SERVICE_NAMES[srv_type]}"
            check_is_valid_srv_type(srv_type)  # loads its type support, as create_service does
            with node.handle:
                impl = _rclpy.Service(node.handle, srv_type, full, qos_profile_parameters.get_c_qos_profile())
            # Not in the node's list of services: the executor leaves its requests to `poll`.
            group = node.default_callback_group
            self._services.append(Service(impl, srv_type, full, _never, group, qos_profile_parameters))
        self._timer = node.create_timer(POLL_S, self.poll, clock=RosClock(clock_type=ClockType.STEADY_TIME))

    def poll(self) -> None:
        """The timer: take new requests; do a slice of the work unless the steps do it."""
        for service in self._services:
            while True:
                try:
                    with service.handle:
                        taken = service.handle.service_take_request(service.srv_type.Request)
                except InvalidHandle:  # destroyed: nothing to take
                    break
                if taken is None or taken[1] is None:
                    break
                self._pending.append(_Request(service, *taken))
        if self._pending and time.monotonic() - self._stepped > STEPS_GONE_S:
            self.work()

    def after_command(self, arrived: float, period: float) -> None:
        """A command has just gone out for the state that came at `arrived` (time.perf_counter):
        the most time until the next state comes, unless the step was late (LATE_SHARE of the
        `period`, s, or more since then: the next state is due soon or already waiting); then the
        slice waits for a later command, MAX_DEFERRED at most in a row."""
        self._stepped = time.monotonic()
        if not self._pending:
            return
        late = time.perf_counter() - arrived > LATE_SHARE * period
        if late and self._deferred < MAX_DEFERRED:
            self._deferred += 1
            return
        self._deferred = 0
        self.work()

    def work(self) -> None:
        """One slice of the first request's way (each well under a period). With the node's
        step marks on (its `trace`, IMCIC_STEP_TRACE), the k-th slice is marked under the key
        10·k + phase: `set_slice_begin` and `set_slice_end` (monotonic ns) and `set_slice_cpu`
        (the CPU ns the thread spent in it)."""
        t0 = time.monotonic_ns()
        c0 = time.thread_time_ns()
        phase = self._pending[0].phase
        self._work()
        c1 = time.thread_time_ns()
        trace = getattr(self._node, "trace", None)
        if trace is not None and trace.enabled:
            self._slices += 1
            trace.mark("set_slice_begin", self._slices * 10 + phase, t0)
            trace.mark("set_slice_end", self._slices * 10 + phase)
            trace.mark("set_slice_cpu", self._slices * 10 + phase, c1 - c0)

    def _work(self) -> None:
        first = self._pending[0]
        worker = self._worker
        if first.phase == 0:
            first.params = [Parameter.from_parameter_msg(p) for p in first.request.parameters]
            first.deadline = time.monotonic() + ANSWER_TIMEOUT_S
            steps = [{p.name: to_python(p.value)} for p in first.params if self._relevant(p.name)]
            if first.service.srv_type is SetParametersAtomically:
                steps = [{k: v for step in steps for k, v in step.items()}]
            if worker is not None and steps:
                first.ticket = worker.submit(self._values(), steps)
            first.phase = 1
        elif first.phase == 1:
            if worker is not None and worker.answered < first.ticket:
                worker.collect()  # absorbs what has come
                news = worker.news()
                if news:
                    self._log().warning(
                        f"parameter check worker gone ({news}): sets are checked here alone, slower"
                    )
                if not worker.gone and worker.answered < first.ticket and time.monotonic() < first.deadline:
                    return
            first.phase = 2
        elif first.phase == 2:
            if first.stages is None:
                first.stages = iter(self._prepare(first.params))
            if next(first.stages, _CHECKED) is _CHECKED:
                first.phase = 3
        elif first.phase == 3:
            first.response = self._apply(first)
            first.phase = 4
        else:
            self._pending.popleft()
            self._send(first, first.response)

    def _apply(self, request: _Request) -> Any:
        """Apply the request as rclpy's ParameterService does; its response."""
        node, srv_type = self._node, request.service.srv_type
        if not request.params:
            request.params = [Parameter.from_parameter_msg(p) for p in request.request.parameters]
        response = srv_type.Response()
        if srv_type is SetParameters:
            for param in request.params:  # one at a time, as rclpy does
                response.results.append(_set(node.set_parameters_atomically, [param]))
        else:
            response.result = _set(node.set_parameters_atomically, request.params)
        return response

    def _send(self, request: _Request, response: Any) -> None:
        try:
            request.service.send_response(response, request.header)
        except Exception as err:
            self._log().warning(f"a parameter set's answer could not be sent: {err}")

    def _log(self) -> Any:
        """The node's logger: its `log` (nodes/log.py's, without rclpy's ms-long lookup of the
        caller) where it has one."""
        return getattr(self._node, "log", None) or self._node.get_logger()

    def close(self) -> None:
        """Answer what is pending (without the worker), then end the timer, the services and
        the worker."""
        while self._pending:
            request = self._pending.popleft()
            self._send(request, request.response if request.phase == 4 else self._apply(request))
        self._node.destroy_timer(self._timer)
        for service in self._services:
            service.destroy()
        self._services.clear()
        if self._worker is not None:
            self._worker.close()


class _Reading:
    """`node` as rclpy's ParameterService sees it: it makes every service but the two sets."""

    def __init__(self, node: Any) -> None:
        self._node = node

    def create_service(self, srv_type: Any, *args: Any, **kwargs: Any) -> Any:
        if srv_type in _SERVICE_NAMES:
            return None
        return self._node.create_service(srv_type, *args, **kwargs)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._node, name)


def _never(request: Any, response: Any) -> Any:
    """The services' callback, which no executor calls (they are not in the node's list)."""
    return response


def controller_parameter_sets(node: Any) -> DeferredParameterSets:
    """The controller `node`'s sets: its parameters checked by a worker, prepared by its core
    (`ImpedanceController.prepare`)."""
    from imcic_ros.core.parameters import CONTROLLER_NODE, specs

    names = specs(CONTROLLER_NODE)

    def prepare(params: list[Parameter]) -> Iterator[None]:
        return node.core.prepare_stages({p.name: to_python(p.value) for p in params if p.name in names})

    worker = CheckWorker()
    # The worker imports the core and makes its own from the node's values now (a URDF arm's in
    # ~1 s), not when the first set is waiting for it.
    worker.submit(node.core.values, [{}])
    return DeferredParameterSets(node, worker, names.__contains__, lambda: node.core.values, prepare)


def _set(
    apply: Callable[[Sequence[Parameter]], SetParametersResult], params: Sequence[Parameter]
) -> SetParametersResult:
    try:
        return apply(params)
    except ParameterNotDeclaredException as err:
        return SetParametersResult(successful=False, reason=str(err))
