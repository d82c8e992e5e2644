"""The four impedance control laws behind one interface, and the registry that picks one by
the controller's `law` parameter.

A law is one module here (a `ControlLaw` subclass) plus its class in `LAWS` below: its
parameters, its `law` choice, its title and colour then reach the controller, the parameter
files, the command line, the tables and the figures from the registry.
"""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType

from imcic_ros.core.laws.base import ArmState, ControlLaw, LawConfig, model_based_torque
from imcic_ros.core.laws.db_ic import DbIc
from imcic_ros.core.laws.im_ic import ImIc
from imcic_ros.core.laws.imc_tde import ImcTde
from imcic_ros.core.laws.pb_ic import PbIc
from imcic_ros.errors import ImcicError, UnknownLawError

__all__ = [
    "LAWS",
    "ArmState",
    "ControlLaw",
    "DbIc",
    "ImIc",
    "ImcTde",
    "LawConfig",
    "PbIc",
    "law_class",
    "make_law",
    "model_based_torque",
    "registry",
]


def registry(*classes: type[ControlLaw]) -> Mapping[str, type[ControlLaw]]:
    """name → class, in the order given; two laws may share neither a name nor a parameter."""
    laws: dict[str, type[ControlLaw]] = {}
    owner: dict[str, str] = {}
    for cls in classes:
        if cls.name in laws:
            raise ImcicError(f"two laws are named {cls.name!r}: {laws[cls.name].__name__} and {cls.__name__}")
        for spec in cls.parameters:
            if spec.name in owner:
                raise ImcicError(f"laws {owner[spec.name]} and {cls.name} both declare the parameter {spec.name!r}")
            owner[spec.name] = cls.name
        laws[cls.name] = cls
    return MappingProxyType(laws)


#: law name (the `law` parameter) → class. The order is that of the parameter files, the
#: `law` choices, the tables and the figures.
LAWS: Mapping[str, type[ControlLaw]] = registry(DbIc, PbIc, ImIc, ImcTde)


def law_class(name: str) -> type[ControlLaw]:
    """The class registered as `name`; UnknownLawError lists the known names."""
    try:
        return LAWS[name]
    except KeyError:
        raise UnknownLawError(f"unknown law {name!r}; known laws: {', '.join(LAWS)}") from None


def make_law(name: str, config: LawConfig) -> ControlLaw:
    """A new law `name` configured with `config` (not yet reset)."""
    return law_class(name)(config)
