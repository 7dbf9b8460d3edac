"""Scenario → world and initial state: the build step, with one RNG stream per component.

Randomness: every draw is a pure function of (seed, stream, entity, time)
(:mod:`netsim.rng`), so two runs of one seed share their random numbers
whatever their planners do. The city alone is drawn from a classic stream,
``SeedSequence(seed, spawn_key=(0,))``: it is one object made before time starts.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from netsim.config.schema import Scenario
from netsim.errors import ConfigError
from netsim.radio.channel import Channel, frequency_caveat
from netsim.rng import Draws
from netsim.world.buildings import Buildings, generate_buildings
from netsim.world.los import inside_footprint
from netsim.world.mobility import (
    Allocator,
    Area,
    Mobility,
    make_allocator,
    make_mobility,
    place_users,
)
from netsim.world.traces import TraceMobility, check_region, load_trace

FloatArray = NDArray[np.float64]

BUILDINGS_STREAM = 0
log = logging.getLogger(__name__)


def city_stream(seed: int) -> np.random.Generator:
    """The random stream the city is drawn from, for a root seed."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(BUILDINGS_STREAM,)))


@dataclass
class World:
    """Everything built from a scenario before time starts."""

    config: Scenario
    buildings: Buildings
    allocator: Allocator
    channel: Channel
    mobility: Mobility
    is_urllc: NDArray[np.bool_]
    ue_pos: FloatArray
    uav_pos: FloatArray
    draws: Draws


def uav_start_positions(sc: Scenario, alloc: Allocator) -> FloatArray:
    """``grid``: centres of a near-square grid of cells; ``hotspots``: above the hotspots."""
    k = sc.uavs.count
    w, h = sc.region.size_m
    if sc.uavs.placement == "hotspots":  # the schema requires users.placement = "hotspots"
        return np.array(alloc.centres[np.arange(k) % len(alloc.centres)], dtype=np.float64)
    nx = math.ceil(math.sqrt(k * w / h))
    ny = math.ceil(k / nx)
    i = np.arange(k)
    return np.column_stack([(i % nx + 0.5) * w / nx, (i // nx + 0.5) * h / ny]).astype(np.float64)


def trace_mobility(sc: Scenario, buildings: Buildings) -> TraceMobility:
    """The users' trace, checked against the scenario (:func:`netsim.config.loader.resolve_trace`
    filled in its count); how many waypoints fall inside a building is a warning."""
    t = sc.users.trace
    trace = load_trace(t.file, str(t.format), t.dims)
    if trace.count != sc.users.count:
        raise ConfigError("users.count", f"the trace has {trace.count} nodes, not {sc.users.count}")
    tm = TraceMobility(trace, t.start_s, t.offset_m)
    check_region(tm, sc.scenario.duration_s, sc.region.size_m)
    indoors = int(np.count_nonzero(inside_footprint(buildings, tm.xy)))
    if indoors:
        log.warning(
            "%s: %d of %d waypoints are inside a building footprint (the trace's map is not the city's?)",
            Path(t.file).name,
            indoors,
            len(tm.xy),
        )
    return tm


def build_world(sc: Scenario) -> World:
    seed = sc.scenario.seed
    size = sc.region.size_m
    buildings = generate_buildings(sc.buildings, size, city_stream(seed))
    if not sc.buildings.two_d and buildings.max_height >= sc.uavs.altitude_m:
        raise ConfigError(
            "uavs.altitude_m",
            f"UAVs fly above every building: altitude {sc.uavs.altitude_m} m is not above the "
            f"tallest building ({buildings.max_height:.1f} m)",
        )
    caveat = frequency_caveat(sc.radio)
    if caveat:
        log.warning("%s", caveat)
    area = Area(size, buildings)
    draws = Draws.of(seed)
    alloc = make_allocator(sc.users, area, draws)
    n = sc.users.count
    classes = None
    if sc.users.mobility == "trace":
        follow = trace_mobility(sc, buildings)
        mobility: Mobility = follow
        ue_pos = follow.start(np.zeros((n, 2)), sc.scenario.epoch_s, draws)
        classes = follow.trace.urllc
    else:
        ue_pos = place_users(sc.users, alloc, draws)
        mobility = make_mobility(sc.users, alloc, draws)
        if sc.users.start == "stationary":
            ue_pos = mobility.start(ue_pos, sc.scenario.epoch_s, draws)
    if classes is not None:
        is_urllc = classes.copy()
    else:
        n_urllc = round(n * sc.users.urllc_fraction)
        is_urllc = np.zeros(n, dtype=bool)
        # the n_urllc users with the smallest per-user draw: a permutation made of per-user numbers
        is_urllc[np.argsort(draws.uniform("kinds", np.arange(n))[:, 0], kind="stable")[:n_urllc]] = True
    return World(
        config=sc,
        buildings=buildings,
        allocator=alloc,
        channel=Channel.from_config(sc.radio, sc.uavs.altitude_m),
        mobility=mobility,
        is_urllc=is_urllc,
        ue_pos=ue_pos,
        uav_pos=uav_start_positions(sc, alloc),
        draws=draws,
    )
