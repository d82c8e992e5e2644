"""The machinery of a parameter declaration: `ParamSpec`, its two shorthands and `validate`.

The declarations themselves live with what they configure: a law's gains on its class
(`ControlLaw.parameters`), everything else in the package `imcic_ros.core.parameters`, one
module per node. This module imports nothing of the project but its errors, so that both can
use it. `ParamSpec`, `double` and `double_array` take every field by keyword.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any, Literal

from imcic_ros.errors import ParameterError

__all__ = ["Kind", "ParamSpec", "double", "double_array", "validate"]

Kind = Literal["double", "double_array", "string", "string_array", "integer", "bool"]


@dataclass(frozen=True)
class ParamSpec:
    """A parameter: `minimum`/`maximum` bound every element (inclusive unless `*_exclusive`),
    `length` fixes an array's size, `choices` a string's values."""

    name: str
    kind: Kind
    default: Any
    unit: str
    description: str
    minimum: float | None = None
    maximum: float | None = None
    minimum_exclusive: bool = False
    length: int | None = None
    choices: tuple[str, ...] | None = None
    read_only: bool = False
    #: raised for a value outside `choices` (the `law` parameter raises UnknownLawError)
    choice_error: type[ParameterError] = ParameterError
    #: a `double_array` that also takes one number, meaning that value for every element (ROS:
    #: a dynamically typed parameter, so that `effort_limit: 100.0` and `[100.0, 80.0]` both load)
    scalar_ok: bool = False
    #: an array that may also be empty, meaning "not given" (the declaration's description says
    #: what stands in for it); ROS: dynamically typed, since an empty list has no element type
    allow_empty: bool = False

    def range_text(self) -> str:
        """The allowed values in words, e.g. '(0, 100] kg' or 'one of db_ic, pb_ic'."""
        if self.choices:
            return "one of " + ", ".join(self.choices)
        if self.kind == "bool":
            return "true or false"
        if self.kind == "string":
            return "any text"
        if self.kind == "string_array":
            return "a list of names" + (", or none" if self.allow_empty else "")
        lo = "-inf" if self.minimum is None else f"{self.minimum:g}"
        hi = "inf" if self.maximum is None else f"{self.maximum:g}"
        left = "(" if (self.minimum is None or self.minimum_exclusive) else "["
        right = ")" if self.maximum is None else "]"
        if self.scalar_ok:
            size = f"one value, or {self.length} (one per joint), each in " if self.length else "values, each in "
        else:
            size = f"{self.length} values, each in " if self.length else ""
        unit = f" {self.unit}" if self.unit and self.unit != "-" else ""
        empty = ", or none" if self.allow_empty else ""
        return f"{size}{left}{lo}, {hi}{right}{unit}{empty}"


def double(
    name: str,
    default: float,
    unit: str,
    description: str,
    minimum: float | None = None,
    maximum: float | None = None,
    minimum_exclusive: bool = False,
    read_only: bool = False,
) -> ParamSpec:
    """A `double` parameter bounded by [minimum, maximum] ((minimum, maximum] with
    `minimum_exclusive`)."""
    return ParamSpec(
        name=name,
        kind="double",
        default=float(default),
        unit=unit,
        description=description,
        minimum=minimum,
        maximum=maximum,
        minimum_exclusive=minimum_exclusive,
        read_only=read_only,
    )


def double_array(
    name: str,
    default: Iterable[float],
    unit: str,
    description: str,
    minimum: float | None = None,
    maximum: float | None = None,
    minimum_exclusive: bool = False,
    length: int | None = 2,
    read_only: bool = False,
    scalar_ok: bool = False,
    allow_empty: bool = False,
) -> ParamSpec:
    """A `double_array` parameter of `length` values (None: any non-empty length), each bounded
    as in `double`; by default two, [x, y]. `scalar_ok`: one number stands for all of them;
    `allow_empty`: [] is allowed too (not given)."""
    return ParamSpec(
        name=name,
        kind="double_array",
        default=[float(v) for v in default],
        unit=unit,
        description=description,
        minimum=minimum,
        maximum=maximum,
        minimum_exclusive=minimum_exclusive,
        length=length,
        read_only=read_only,
        scalar_ok=scalar_ok,
        allow_empty=allow_empty,
    )


def _number(spec: ParamSpec, v: Any, where: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ParameterError(f"{spec.name}{where} must be a number, got {v!r}")
    f = float(v)
    if not math.isfinite(f):
        raise ParameterError(f"{spec.name}{where} must be finite, got {v!r}")
    lo, hi = spec.minimum, spec.maximum
    if (lo is not None and (f < lo or (spec.minimum_exclusive and f == lo))) or (hi is not None and f > hi):
        raise ParameterError(f"{spec.name}{where} = {v!r} is out of range: allowed {spec.range_text()}")
    return f


def validate(spec: ParamSpec, value: Any) -> Any:
    """The value normalised to its kind (float, list of floats, int, str, bool), or ParameterError
    naming the parameter and the allowed range."""
    if spec.kind == "string":
        if not isinstance(value, str):
            raise ParameterError(f"{spec.name} must be a string, got {value!r}")
        if spec.choices and value not in spec.choices:
            raise spec.choice_error(f"{spec.name} = {value!r} is not allowed: {spec.range_text()}")
        return value
    if spec.allow_empty and value is None:  # an empty list in a ROS parameter file loads as "not set"
        return []
    if spec.kind == "string_array":
        if (
            isinstance(value, (str, bytes))
            or not hasattr(value, "__iter__")
            or not all(isinstance(v, str) for v in value)
        ):
            raise ParameterError(f"{spec.name} must be a list of strings, got {value!r}")
        names = list(value)
        if spec.allow_empty and not names:
            return names
        if spec.length is not None and len(names) != spec.length:
            raise ParameterError(f"{spec.name} must have {spec.length} names, got {len(names)}: {names!r}")
        if len(set(names)) != len(names):
            raise ParameterError(f"{spec.name} must name each one once, got {names!r}")
        return names
    if spec.kind == "bool":
        if not isinstance(value, bool):
            raise ParameterError(f"{spec.name} must be true or false, got {value!r}")
        return value
    if spec.kind == "integer":
        if isinstance(value, bool) or not isinstance(value, int):
            raise ParameterError(f"{spec.name} must be an integer, got {value!r}")
        return int(_number(spec, value, ""))
    if spec.kind == "double":
        return _number(spec, value, "")
    if spec.scalar_ok and isinstance(value, (int, float)) and not isinstance(value, bool):
        return [_number(spec, value, "")] * (spec.length or 1)
    if isinstance(value, (str, bytes)) or not hasattr(value, "__iter__"):
        raise ParameterError(f"{spec.name} must be a list of numbers, got {value!r}")
    items = list(value)
    if spec.allow_empty and not items:
        return items
    if spec.scalar_ok and len(items) == 1:  # [v]: v for every element
        return [_number(spec, items[0], "[0]")] * (spec.length or 1)
    if spec.length is not None and len(items) != spec.length:
        raise ParameterError(f"{spec.name} must have {spec.length} values, got {len(items)}: {items!r}")
    if not items:
        raise ParameterError(f"{spec.name} must not be empty")
    return [_number(spec, v, f"[{i}]") for i, v in enumerate(items)]
