"""The decision cycle (Algorithm 1): `algorithm` runs the named steps, one module per step (see its docstring)."""

from governor.cycle.algorithm import DecisionCycle
from governor.cycle.epoch import EpochInputs, Stats
from governor.cycle.policy import ForestMode, GateMode, Policy, RepairMode
from governor.cycle.sources import Gate, ProposalSource, RepairSource
from governor.messages import Report
from governor.cycle.surveys import survey_point
from governor.model import DIAGNOSTIC_PREFIXES, is_diagnostic

__all__ = [
    "DIAGNOSTIC_PREFIXES",
    "DecisionCycle",
    "EpochInputs",
    "ForestMode",
    "Gate",
    "GateMode",
    "Policy",
    "ProposalSource",
    "RepairMode",
    "RepairSource",
    "Report",
    "Stats",
    "is_diagnostic",
    "survey_point",
]
