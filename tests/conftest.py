"""Shared fixtures: seeded RNGs, SimPy environments, scenario files and small scenarios."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import simpy

from netsim.config import Scenario, apply_overrides, validate_mapping

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = sorted((ROOT / "scenarios").glob("*.toml"))


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


@pytest.fixture
def env() -> simpy.Environment:
    return simpy.Environment()


@pytest.fixture
def make_scenario() -> Callable[..., Scenario]:
    """A validated scenario from dotted overrides, e.g. make_scenario("users.count=3")."""

    def make(*overrides: str, base: dict[str, Any] | None = None) -> Scenario:
        data = apply_overrides(base or {}, ["scenario.duration_s=30.0", *overrides])
        return validate_mapping(data, "<test>")

    return make
