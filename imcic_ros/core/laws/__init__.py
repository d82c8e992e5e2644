"""The four impedance control laws behind one interface, and the registry that picks one by
the controller's `law` parameter."""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType

from imcic_ros.core.laws.base import ArmState, ControlLaw, LawConfig, model_based_torque
from imcic_ros.core.laws.db_ic import DbIc
from imcic_ros.core.laws.im_ic import ImIc
from imcic_ros.core.laws.imc_tde import ImcTde
from imcic_ros.core.laws.pb_ic import PbIc
from imcic_ros.errors import UnknownLawError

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
]

#: law name (the `law` parameter) → class.
LAWS: Mapping[str, type[ControlLaw]] = MappingProxyType({cls.name: cls for cls in (DbIc, PbIc, ImIc, ImcTde)})


def law_class(name: str) -> type[ControlLaw]:
    """The class registered as `name`; UnknownLawError lists the known names."""
    try:
        return LAWS[name]
    except KeyError:
        raise UnknownLawError(f"unknown law {name!r}; known laws: {', '.join(LAWS)}") from None


def make_law(name: str, config: LawConfig) -> ControlLaw:
    """A new law `name` configured with `config` (not yet reset)."""
    return law_class(name)(config)
