"""Scenario → world and initial state: the build step, with one RNG stream per component.

Randomness: one root seed → ``SeedSequence(seed, spawn_key=(stream,))`` → a
``Generator`` per component. Each stream has a fixed id, so adding a stream
never changes the numbers another one draws.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from netsim.config.schema import Scenario
from netsim.errors import ConfigError
from netsim.radio.channel import Channel
from netsim.world.buildings import Buildings, generate_buildings
from netsim.world.mobility import (
    Allocator,
    Area,
    Mobility,
    make_allocator,
    make_mobility,
    place_users,
)

FloatArray = NDArray[np.float64]

STREAMS: dict[str, int] = {
    "buildings": 0,
    "hotspots": 1,
    "placement": 2,
    "kinds": 3,
    "mobility": 4,
    "shadowing": 5,
    "fading": 6,
}


def stream(seed: int, name: str) -> np.random.Generator:
    """The random stream of one component for a root seed."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(STREAMS[name],)))


@dataclass
class World:
    """Everything built from a scenario before time starts."""

    config: Scenario
    buildings: Buildings
    area: Area
    allocator: Allocator
    channel: Channel
    mobility: Mobility
    is_urllc: NDArray[np.bool_]
    ue_pos: FloatArray
    uav_pos: FloatArray
    rng_mobility: np.random.Generator
    rng_shadowing: np.random.Generator
    rng_fading: np.random.Generator


def uav_start_positions(sc: Scenario, alloc: Allocator) -> FloatArray:
    """``grid``: centres of a near-square grid of cells; ``hotspots``: above the hotspots."""
    k = sc.uavs.count
    w, h = sc.region.size_m
    if sc.uavs.placement == "hotspots":
        if len(alloc.centres) == 0:
            raise ConfigError("uavs.placement", "'hotspots' needs users.placement = 'hotspots'")
        return np.array(alloc.centres[np.arange(k) % len(alloc.centres)], dtype=np.float64)
    nx = math.ceil(math.sqrt(k * w / h))
    ny = math.ceil(k / nx)
    i = np.arange(k)
    return np.column_stack([(i % nx + 0.5) * w / nx, (i // nx + 0.5) * h / ny]).astype(np.float64)


def build_world(sc: Scenario) -> World:
    seed = sc.scenario.seed
    size = sc.region.size_m
    buildings = generate_buildings(sc.buildings, size, stream(seed, "buildings"))
    if not sc.buildings.two_d and buildings.max_height >= sc.uavs.altitude_m:
        raise ConfigError(
            "uavs.altitude_m",
            f"UAVs fly above every building: altitude {sc.uavs.altitude_m} m is not above the "
            f"tallest building ({buildings.max_height:.1f} m)",
        )
    area = Area(size, buildings)
    alloc = make_allocator(sc.users, area, stream(seed, "hotspots"))
    ue_pos = place_users(sc.users, alloc, stream(seed, "placement"))
    n = sc.users.count
    n_urllc = round(n * sc.users.urllc_fraction)
    is_urllc = np.zeros(n, dtype=bool)
    is_urllc[stream(seed, "kinds").permutation(n)[:n_urllc]] = True
    rng_mob = stream(seed, "mobility")
    return World(
        config=sc,
        buildings=buildings,
        area=area,
        allocator=alloc,
        channel=Channel.from_config(sc.radio),
        mobility=make_mobility(sc.users, alloc, rng_mob),
        is_urllc=is_urllc,
        ue_pos=ue_pos,
        uav_pos=uav_start_positions(sc, alloc),
        rng_mobility=rng_mob,
        rng_shadowing=stream(seed, "shadowing"),
        rng_fading=stream(seed, "fading"),
    )
