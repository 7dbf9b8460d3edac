"""Scenario configuration: schema, loading, ``--set`` overrides."""

from netsim.config.loader import LoadedScenario, apply_overrides, load_scenario, validate_mapping
from netsim.config.schema import Scenario, check_scenario

__all__ = [
    "LoadedScenario",
    "Scenario",
    "apply_overrides",
    "check_scenario",
    "load_scenario",
    "validate_mapping",
]
