"""The paper's experiments 1 and 2 (docs/scenario.md) under a named profile, and the paper's
own figures to compare with.

Experiment 1 (Section IV-B): the four laws under the controller's 10 % mass error, without
and with the 6 kg payload (carried from t = 0, unknown to the controller), plus PB-IC at the
paper's gains (ωn = 100 rad/s, ζ = 1: the gains whose free-space deviation is the paper's
0.6 mm, labelled as such). Experiment 2 (Section IV-C): the proposed law under four impedance
sets, no payload (*assumed*: the paper does not say whether Fig. 10 carries the payload).
Every run is made under one profile (imcic_ros/core/profiles.py: `paper` or `realistic`),
whose name each report carries.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from imcic_ros.core.laws import LAWS
from imcic_ros.core.profiles import experiment_profile
from imcic_ros.core.profiles import profile as get_profile

__all__ = ["IMPEDANCE_SETS", "PAPER_FIGURES", "PB_IC_PAPER_GAINS", "PB_IC_PAPER_LABEL", "Experiment", "experiments"]

#: The paper's own figures (its trajectory differs from ours: compare order and ratios).
PAPER_FIGURES: dict[str, Any] = {
    "max_free_deviation_mm": {"db_ic": 56.04, "im_ic": 55.97, "pb_ic": 0.6, "imc_tde": 0.02},
    "impact_force_n_payload": {"pb_ic": 75.6, "imc_tde": 60.2},
    "keeps_contact_6_15_payload": {"db_ic": False, "im_ic": False, "pb_ic": False, "imc_tde": True},
}

#: PB-IC at the inner-loop gains whose free-space deviation is the paper's Table 1 0.6 mm.
PB_IC_PAPER_GAINS = {"pb_ic.kp": [1e4, 1e4], "pb_ic.kv": [200.0, 200.0]}
PB_IC_PAPER_LABEL = "PB-IC, paper gains (ωn = 100 rad/s: the paper's 0.6 mm)"

IMPEDANCE_SETS: dict[str, tuple[float, float]] = {
    # name: (Bd N·s/m, Kd N/m), Md = 20 kg; (b) is *assumed* (cut from the paper's text).
    "a": (900.0, 400.0),
    "b": (900.0, 1000.0),
    "c": (1200.0, 1000.0),
    "d": (1200.0, 2000.0),
}


@dataclass(frozen=True)
class Experiment:
    """One run: a name, its group ("laws" or "impedance"), the profile it runs under and the
    parameter overrides on top of the profile's."""

    name: str
    group: str
    controller: dict[str, Any]
    sim: dict[str, Any] = field(default_factory=dict)
    label: str = ""
    profile: str = "paper"

    def values(self) -> tuple[dict[str, Any], dict[str, Any]]:
        """(controller, simulator) overrides: the profile's, then the experiment's."""
        p = get_profile(self.profile)
        return {**p.controller, **self.controller}, {**p.sim, **self.sim}

    @property
    def law(self) -> str:
        return str(self.controller["law"])

    @property
    def title(self) -> str:
        """The report's label: `label`, else the law's `title` (its name if unregistered)."""
        cls = LAWS.get(self.law)
        return self.label or (cls.title if cls else self.law)

    @property
    def payload_mass(self) -> float:
        return float(self.sim.get("payload_mass", 0.0))


def experiments(laws: Sequence[str] = tuple(LAWS), profile: str = "paper") -> list[Experiment]:
    """Experiments 1 and 2 of docs/scenario.md under `profile` (12 runs with all four laws), plus
    PB-IC at the paper's gains and each of the profile's variants of the proposed law
    (`Profile.variants`), with and without the payload (2 runs each)."""
    experiment_profile(profile)
    out = []
    for payload in (0.0, 6.0):
        sim = {"payload_mass": payload}
        for law in laws:
            out.append(Experiment(f"{law}_payload{payload:g}", "laws", {"law": law}, sim, profile=profile))
        if "pb_ic" in laws:
            ctl = {"law": "pb_ic", **PB_IC_PAPER_GAINS}
            name = f"pb_ic_wn100_payload{payload:g}"
            out.append(Experiment(name, "laws", ctl, sim, PB_IC_PAPER_LABEL, profile=profile))
        if "imc_tde" in laws:
            # The profile's variants of the proposed law (e.g. the observer estimate, tuned for
            # the realistic profile's sensors), beside the law as published.
            for variant, overrides in get_profile(profile).variants.items():
                ctl = {"law": "imc_tde", **overrides}
                label = f"proposed, {overrides.get('tde.estimator', variant)} estimate ({variant})"
                out.append(Experiment(f"{variant}_payload{payload:g}", "laws", ctl, sim, label, profile=profile))
    if "imc_tde" in laws:
        for key, (bd, kd) in IMPEDANCE_SETS.items():
            ctl = {"law": "imc_tde", "impedance.damping": [bd, bd], "impedance.stiffness": [kd, kd]}
            out.append(Experiment(f"imc_tde_impedance_{key}", "impedance", ctl, profile=profile))
    return out
