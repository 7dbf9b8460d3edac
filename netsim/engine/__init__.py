"""Building a simulation from a scenario, and the SimPy processes that run it."""

from netsim.engine.build import World, build_world, city_stream
from netsim.engine.simulation import Phase, RunResult, Simulation, run_scenario

__all__ = ["Phase", "RunResult", "Simulation", "World", "build_world", "city_stream", "run_scenario"]
