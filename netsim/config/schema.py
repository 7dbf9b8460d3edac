"""The scenario schema: frozen, validated configuration objects.

Every key, its unit, default and range is documented in ``docs/scenarios.md``;
keep the two in step. Field names are a public interface (sweep files and
``--set`` use them), so rename nothing.

Cross-field rules that need the whole scenario (UAV above every building,
v_max ≤ V_max, Δt a multiple of the tick, ...) live in :func:`check_scenario`
so that each error names the key it is about.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Annotated, Literal

from pydantic import AfterValidator, BaseModel, BeforeValidator, ConfigDict, Field, model_validator

from netsim.errors import ConfigError


class _Section(BaseModel):
    # inf (no battery, unbounded acceleration) is written as the JSON constant Infinity, which
    # Python's json and the log reader read back
    model_config = ConfigDict(frozen=True, extra="forbid", strict=True, ser_json_inf_nan="constants")


# Every number has an upper bound too: a huge value is a typo, not a scenario.
Pos = Annotated[float, Field(gt=0, le=1e6, allow_inf_nan=False)]


def _finite_at_most(bound: float) -> Callable[[float], float]:
    def check(v: float) -> float:
        if math.isfinite(v) and v > bound:
            raise ValueError(f"must be at most {bound:g}, or inf")
        return v

    return check


def _slots_or_auto(v: object) -> int | str:
    if v == "auto" or (isinstance(v, int) and not isinstance(v, bool) and 0 <= v <= 10_000):
        return v
    raise ValueError('must be "auto" or a whole number of slots from 0 to 10000')


# a count of slots from 0 to 10⁴, or "auto" (a meaning: chosen from the motion)
SlotsOrAuto = Annotated[int | Literal["auto"], BeforeValidator(_slots_or_auto)]


# > 0 and either at most 10⁶ or inf (inf is a meaning: no battery, unbounded acceleration)
InfOr1e6 = Annotated[float, Field(gt=0), AfterValidator(_finite_at_most(1e6))]
InfOrTime = Annotated[float, Field(ge=0), AfterValidator(_finite_at_most(1e7))]  # [s]; inf: never
NonNeg = Annotated[float, Field(ge=0, le=1e6, allow_inf_nan=False)]
Finite = Annotated[float, Field(ge=-1000, le=1000, allow_inf_nan=False)]
Finite1e6 = Annotated[float, Field(ge=-1e6, le=1e6, allow_inf_nan=False)]
Range = tuple[NonNeg, NonNeg]


NAME_PATTERN = r"^[A-Za-z0-9_-][A-Za-z0-9_.-]*$"  # a file name part: no "..", no hidden names
WARMUP_S = 30.0  # 10 planning slots of the paper (Δt = 3 s): docs/statistics.md measures it


def default_warmup_s(duration_s: float, epoch_s: float) -> float:
    """``scenario.warmup_s`` when the scenario does not set it, in whole epochs: 30 s rounded
    down to whole epochs (at least one), but at most the first half of the run, so that every
    run measures something."""
    want = max(1, math.floor(WARMUP_S / epoch_s + 1e-9))
    half = math.floor(duration_s / 2 / epoch_s + 1e-9)
    return min(want, half) * epoch_s


class ScenarioSection(_Section):
    name: Annotated[str, Field(min_length=1, max_length=64, pattern=NAME_PATTERN)] = "scenario"
    seed: Annotated[int, Field(ge=0, lt=2**63)] = 0
    duration_s: Annotated[float, Field(gt=0, le=10 * 86400, allow_inf_nan=False)] = 300.0
    tick_s: Annotated[float, Field(ge=0.001, le=3600, allow_inf_nan=False)] = 0.5
    epoch_s: Annotated[float, Field(ge=0.001, le=3600, allow_inf_nan=False)] = 3.0
    # simulated, logged and replayed, but left out of every metric (docs/statistics.md);
    # unset, it is default_warmup_s(duration_s, epoch_s), resolved here so logs record the value
    warmup_s: Annotated[float, Field(ge=0, le=10 * 86400, allow_inf_nan=False)] = WARMUP_S

    @model_validator(mode="before")
    @classmethod
    def _resolve_warmup(cls, data: object) -> object:
        if isinstance(data, dict) and "warmup_s" not in data:
            duration, epoch = data.get("duration_s", 300.0), data.get("epoch_s", 3.0)
            # before validation anything may be here: resolve only from sane numbers, and let
            # the field checks report the rest
            sane = all(
                isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) and lo <= v <= 1e7
                for v, lo in ((duration, 1e-3), (epoch, 1e-3))
            )
            if sane:
                data = {**data, "warmup_s": default_warmup_s(float(duration), float(epoch))}
        return data


class RegionSection(_Section):
    size_m: tuple[
        Annotated[float, Field(gt=0, le=100_000, allow_inf_nan=False)],
        Annotated[float, Field(gt=0, le=100_000, allow_inf_nan=False)],
    ] = (400.0, 400.0)


class RandomWaypointSection(_Section):
    """ns-3 RandomWaypointMobilityModel: Speed ~ U[min_speed, speed_mps], Pause ~ U[0, pause_s]."""

    min_speed_mps: NonNeg = 0.3
    pause_s: NonNeg = 0.0


class RandomWalkSection(_Section):
    """ns-3 RandomWalk2dMobilityModel in Mode=Time: redraw speed and direction every Time."""

    min_speed_mps: NonNeg = 0.3
    change_every_s: Pos = 3.0


class GaussMarkovSection(_Section):
    """ns-3 GaussMarkovMobilityModel: Alpha, MeanVelocity, NormalVelocity, NormalDirection."""

    alpha: Annotated[float, Field(ge=0, le=1, allow_inf_nan=False)] = 0.85
    mean_speed_mps: NonNeg = 1.0
    speed_std_mps: NonNeg = 0.3
    direction_std_rad: NonNeg = 0.4


TRACE_FORMATS = ("ns2", "bonnmotion", "sumo_fcd", "csv")


class TraceSection(_Section):
    """``users.mobility = "trace"``: users follow a recorded mobility trace (docs/inputs.md)."""

    file: str = ""
    format: Literal["ns2", "bonnmotion", "sumo_fcd", "csv"] | None = None
    # BonnMotion: 2 (t x y) or 3 (t x y z) numbers per waypoint after the time; "auto" reads
    # the .params file beside the trace (J=3D), else the line lengths
    dims: Literal["auto", 2, 3] = "auto"
    start_s: Annotated[float, Field(ge=0, le=1e7, allow_inf_nan=False)] = 0.0  # trace time at t = 0
    offset_m: tuple[Finite1e6, Finite1e6] = (0.0, 0.0)  # added to the trace's x, y


class UsersSection(_Section):
    count: Annotated[int, Field(ge=0, le=1_000_000)] = 35
    urllc_fraction: Annotated[float, Field(ge=0, le=1, allow_inf_nan=False)] = 0.4
    speed_mps: Annotated[float, Field(ge=0, le=100, allow_inf_nan=False)] = 1.5
    height_m: Annotated[float, Field(ge=0, le=100, allow_inf_nan=False)] = 1.5
    min_separation_m: Annotated[float, Field(ge=0, le=100, allow_inf_nan=False)] = 0.5
    placement: Literal["uniform", "hotspots"] = "uniform"
    # "stationary": each mobility model starts in its stationary regime; "uniform": every user
    # starts at a uniform point with a fresh model state (inside the transient)
    start: Literal["stationary", "uniform"] = "stationary"
    hotspots: Annotated[int, Field(ge=1, le=10_000)] = 3
    hotspot_radius_m: Pos = 40.0
    # "trace": positions from users.trace (count, speed and classes come from the file)
    mobility: Literal["random_waypoint", "random_walk", "gauss_markov", "constant_velocity", "trace"] = (
        "random_waypoint"
    )
    random_waypoint: RandomWaypointSection = RandomWaypointSection()
    random_walk: RandomWalkSection = RandomWalkSection()
    gauss_markov: GaussMarkovSection = GaussMarkovSection()
    trace: TraceSection = TraceSection()


class RotarySection(_Section):
    """A rotary-wing UAV's physical parameters (Zeng, Xu & Zhang 2019, Table I; docs/energy.md):
    the model's derived terms (solidity, disc area, P0, Pi, v0, d0) are computed from these."""

    weight_n: Pos = 20.0  # W, aircraft weight [N]
    air_density_kgm3: Pos = 1.225  # ρ
    rotor_radius_m: Pos = 0.4  # R
    blade_angular_velocity_rads: Pos = 300.0  # Ω [rad/s]
    blades: Annotated[int, Field(ge=1, le=64)] = 4  # b
    blade_chord_m: Pos = 0.0157  # c
    fuselage_drag_area_m2: Pos = 0.0151  # S_FP, the fuselage's equivalent flat-plate area
    induced_correction: Annotated[float, Field(ge=0, le=10, allow_inf_nan=False)] = 0.1  # k
    profile_drag_coefficient: Annotated[float, Field(ge=0, le=10, allow_inf_nan=False)] = 0.012  # δ


class FixedWingSection(_Section):
    """A fixed-wing UAV's physical parameters (Zeng & Zhang 2017; docs/energy.md): c1 and c2
    are computed from these (the defaults give the paper's c1 = 9.26e-4, c2 = 2250)."""

    weight_n: Pos = 100.0  # W [N]
    air_density_kgm3: Pos = 1.225  # ρ
    wing_area_m2: Pos = 0.2566  # S
    zero_lift_drag: Pos = 0.00589  # C_D0
    oswald_efficiency: Annotated[float, Field(gt=0, le=1, allow_inf_nan=False)] = 0.9  # e0
    aspect_ratio: Pos = 10.0  # A_R
    max_lift_coefficient: Annotated[float, Field(gt=0, le=10, allow_inf_nan=False)] = 1.2  # sets stall
    loiter_radius_m: Pos = 30.0  # the circle it holds a position on


class EnergySection(_Section):
    # "rotary": propulsion power P(V) of a rotary-wing UAV; "fixed_wing": level flight above
    # stall, loitering to hold a position; "none": no propulsion cost
    model: Literal["rotary", "fixed_wing", "none"] = "rotary"
    comm_w: Annotated[float, Field(ge=0, le=1e6, allow_inf_nan=False)] = 0.0  # communication, constant
    rotary: RotarySection = RotarySection()
    fixed_wing: FixedWingSection = FixedWingSection()


class UavsSection(_Section):
    count: Annotated[int, Field(ge=1, le=10_000)] = 3
    antennas: Annotated[int, Field(ge=1, le=4096)] = 8
    coverage_radius_m: Pos = 46.0
    altitude_m: Annotated[float, Field(gt=0, le=10_000, allow_inf_nan=False)] = 50.0
    max_speed_mps: Annotated[float, Field(ge=0, le=500, allow_inf_nan=False)] = 10.0
    placement: Literal["hotspots", "grid"] = "grid"
    # the least horizontal distance between two UAVs at every instant (planners that plan as
    # a fleet keep it: "joint"; every run logs the least pairwise distance per tick)
    min_separation_m: Annotated[float, Field(ge=0, le=10_000, allow_inf_nan=False)] = 10.0
    # the bound on horizontal acceleration (docs/energy.md, "Kinematics"): a slot's move is
    # rest to rest, joint's trips carry their speed; inf is the paper's constant-speed motion
    # (a UAV covers V_max·Δt in a slot)
    max_accel_mps2: InfOr1e6 = 5.0
    # the battery [Wh] (inf: never runs out) and the state of charge at which a UAV leaves
    # for uavs.base (a point [m]; default the region's corner (0, 0)) at its best-range speed
    battery_wh: InfOr1e6 = math.inf
    reserve_fraction: Annotated[float, Field(ge=0, lt=1, allow_inf_nan=False)] = 0.2
    base: tuple[NonNeg, NonNeg] = (0.0, 0.0)
    swap_s: InfOrTime = math.inf  # from landing to take-off with a fresh battery
    energy: EnergySection = EnergySection()


class ManhattanSection(_Section):
    block_m: Pos = 50.0
    street_m: Pos = 20.0


class BuildingsSection(_Section):
    kind: Literal["random", "manhattan", "file", "none"] = "random"
    file: str = ""
    # kind = "file": the coordinates' reference system; "auto" reads longitude/latitude when
    # they are (and says so), "local" metres of the region, "wgs84" degrees (RFC 7946)
    crs: Literal["auto", "local", "wgs84"] = "auto"
    storey_m: Annotated[float, Field(gt=0, le=100, allow_inf_nan=False)] = 3.0  # × building:levels
    default_height_m: Annotated[float, Field(gt=0, le=10_000, allow_inf_nan=False)] = 10.0  # no height
    count: Annotated[int, Field(ge=0, le=1_000_000)] = 20
    size_m: Range = (10.0, 30.0)
    height_m: Range = (10.0, 40.0)
    min_gap_m: NonNeg = 4.0
    two_d: bool = False
    manhattan: ManhattanSection = ManhattanSection()


Beta = Annotated[float, Field(gt=0, le=10, allow_inf_nan=False)]
Sigma = Annotated[float, Field(ge=0, le=50, allow_inf_nan=False)]


class LosParams(_Section):
    """LoS path loss eq. (1) PL = α + 10β·log10(d) [dB], shadowing std σ [dB] (Table I)."""

    alpha_db: Finite = 69.8
    beta: Beta = 2.0
    sigma_db: Sigma = 3.1


class NlosParams(_Section):
    """NLoS path loss eq. (1) PL = α + 10β·log10(d) [dB], shadowing std σ [dB] (Table I)."""

    alpha_db: Finite = 82.7
    beta: Beta = 2.69
    sigma_db: Sigma = 8.7


class AlHouraniSection(_Section):
    """Al-Hourani, Kandeepan & Lardner (2014): P_LoS(θ) = 1/(1 + a·exp(−b(θ − a))), θ in
    degrees, and excess losses η over free space; ``environment`` picks the letter's
    parameter set, and any of a, b, eta_los_db, eta_nlos_db set here replaces its value."""

    environment: Literal["suburban", "urban", "dense_urban", "high_rise_urban"] = "urban"
    a: Annotated[float, Field(gt=0, le=100, allow_inf_nan=False)] | None = None
    b: Annotated[float, Field(gt=0, le=10, allow_inf_nan=False)] | None = None
    eta_los_db: Annotated[float, Field(ge=0, le=100, allow_inf_nan=False)] | None = None
    eta_nlos_db: Annotated[float, Field(ge=0, le=100, allow_inf_nan=False)] | None = None
    # the letter gives mean excess losses; shadowing about them is this std [dB]
    sigma_los_db: Sigma = 0.0
    sigma_nlos_db: Sigma = 0.0


class RadioSection(_Section):
    # the path loss model (docs/model.md, "Channels"): "nyu73" the paper's eq. (1) with
    # radio.los / radio.nlos (fitted at 73 GHz), "al_hourani" Al-Hourani et al. (2014),
    # "tr36777_uma" / "tr36777_umi" 3GPP TR 36.777 Annex B, UMa-AV / UMi-AV
    model: Literal["nyu73", "al_hourani", "tr36777_uma", "tr36777_umi"] = "nyu73"
    # where a link's LoS state comes from: "geometry" the city's buildings; "statistical" a
    # draw from the model's P_LoS per (user, UAV, epoch), common to every planner
    los_state: Literal["geometry", "statistical"] = "geometry"
    frequency_ghz: Annotated[float, Field(gt=0, le=1000, allow_inf_nan=False)] = 73.0
    tx_power_dbm: Annotated[float, Field(ge=-50, le=60, allow_inf_nan=False)] = 30.0
    bandwidth_hz: Annotated[float, Field(gt=0, le=1e11, allow_inf_nan=False)] = 1e6
    tx_gain_dbi: Annotated[float, Field(ge=-30, le=60, allow_inf_nan=False)] = 10.0
    rx_gain_dbi: Annotated[float, Field(ge=-30, le=60, allow_inf_nan=False)] = 0.0
    noise_figure_db: Annotated[float, Field(ge=0, le=30, allow_inf_nan=False)] = 8.0
    rician_k: Annotated[float, Field(ge=0, le=1000, allow_inf_nan=False)] = 2.0
    shadowing: bool = True
    los: LosParams = LosParams()
    nlos: NlosParams = NlosParams()
    al_hourani: AlHouraniSection = AlHouraniSection()


class TrafficSection(_Section):
    urllc_rate_bps: Annotated[float, Field(gt=0, le=1e12, allow_inf_nan=False)] = 10e6


class AssociationSection(_Section):
    stickiness: Annotated[float, Field(ge=0, le=1, allow_inf_nan=False)] = 0.1
    # who is served in a slot (docs/model.md, "Admission"): "all" every user the association
    # serves; "planned" the paper's accounting: a URLLC user (in the planner's view of classes)
    # only on the UAV whose plan covers it, an eMBB user on any UAV in range
    admission: Literal["all", "planned"] = "all"


class JointSection(_Section):
    """The ``joint`` planner (docs/planners.md): solver, candidates, search effort."""

    # "exact": a MILP (HiGHS) over every UAV's candidates x users; "fast": greedy then local
    # search over the lattice and each user's nearest point; "auto": exact for fleets of at most
    # exact_max_uavs UAVs with at most exact_max_users users within reach + R of one, else fast
    solver: Literal["exact", "fast", "auto"] = "auto"
    cell_m: Annotated[float, Field(ge=0.5, le=100, allow_inf_nan=False)] = 5.0
    exact_max_uavs: Annotated[int, Field(ge=0, le=10_000)] = 4
    exact_max_users: Annotated[int, Field(ge=0, le=1_000_000)] = 64
    local_search_rounds: Annotated[int, Field(ge=0, le=1000)] = 4
    # look-ahead: a UAV relocates toward a disk of the upper bound's optimum when serving its
    # users there for the horizon's remaining slots beats what it serves here over the horizon
    # (0: the one-slot objective alone; "auto": as far as 10 slots at V_max take a UAV, 10 in
    # the paper's motion, the slots a trip of 10·V_max·Δt takes with a_max finite:
    # netsim.planning.joint.look_ahead_slots)
    horizon_slots: SlotsOrAuto = "auto"


class PlannerSection(_Section):
    kind: Literal["hover", "centroid", "paper", "benchmark", "exact", "joint"] = "exact"
    cell_m: Annotated[float, Field(ge=0.1, le=100, allow_inf_nan=False)] = 1.0
    zone: Literal["apollonius", "meb"] = "apollonius"
    embb_average: Literal["overlap", "area"] = "overlap"
    # covered(z, i): over the whole disk minus the footprints, from shadow polygons ("exact"),
    # or over the disk's lattice points (the reading netsim had before, for comparison)
    coverage: Literal["exact", "lattice"] = "exact"
    # Algorithm 2's T(z): exact LoS / NLoS areas of each eMBB disk with a polar quadrature
    # ("polar"), or the mean over the disk's lattice points (the paper's reading, for comparison)
    embb_quadrature: Literal["polar", "lattice"] = "polar"
    # the candidate targets: e_0 and the lattice of A, plus the vertices of the users' coverable
    # disks' arrangement ("vertices": the optimum no longer hangs on the lattice's offset)
    candidates: Literal["vertices", "lattice"] = "vertices"
    reliability_epsilon: Annotated[float, Field(gt=0, le=1, allow_inf_nan=False)] = 1.0
    # what r_i = |v|·Δt is made of: the slot's own velocity (an oracle), v_max, or the last slot's
    radius_source: Literal["slot", "max", "last"] = "slot"
    # paper and exact: also plan for the unserved users within reach + R of the UAV (each
    # claimed by the nearest UAV); off, the paper's planners see only the users they serve
    include_unserved: bool = False
    # λ [Mbit/J], paper, exact and joint (docs/energy.md, "Energy-aware planning"): after the
    # URLLC (and, for joint, served-users) tiers, a target z is judged by T(z)·Δt − λ·E(z), the
    # slot's eMBB data less λ times its propulsion energy, ties to the least energy; 0: by T(z)
    # alone, ties to the least displacement (the paper)
    energy_weight: Annotated[float, Field(ge=0, le=1e6, allow_inf_nan=False)] = 0.0
    joint: JointSection = JointSection()


BOUND_MAX_USERS = 400  # the per-epoch upper bound is an exact MILP: kept to scenarios this size


class MetricsSection(_Section):
    # per epoch, the most users K disks of radius R could serve (l each, URLLC first) if the
    # UAVs could jump anywhere: logged on /metrics, and the summary's served_bound_fraction
    upper_bound: bool = False


class LogSection(_Section):
    # /link/candidates: every (user, UAV) pair within R per epoch (LoS, distance, mean SNR)
    candidate_links: bool = False
    # /foxglove/buildings, /foxglove/scene and /foxglove/users: the run as a Foxglove 3-D scene
    foxglove: bool = True


class Scenario(_Section):
    """A whole scenario file. Every section has defaults; unknown keys are errors."""

    scenario: ScenarioSection = ScenarioSection()
    region: RegionSection = RegionSection()
    users: UsersSection = UsersSection()
    uavs: UavsSection = UavsSection()
    buildings: BuildingsSection = BuildingsSection()
    radio: RadioSection = RadioSection()
    traffic: TrafficSection = TrafficSection()
    association: AssociationSection = AssociationSection()
    planner: PlannerSection = PlannerSection()
    metrics: MetricsSection = MetricsSection()
    log: LogSection = LogSection()


def _is_multiple(value_s: float, base_s: float) -> bool:
    ratio = value_s / base_s
    return abs(ratio - round(ratio)) < 1e-9 * max(1.0, ratio)


MIN_SPEED = 1e-3  # m/s: a user slower than 1 mm/s is standing; below ~1e-300 a leg's slot count overflows
MAX_EFFICIENCY = 100  # bit/s/Hz: 2^100 overflows nothing, and no radio comes near it


def _to_ms(value_s: float) -> float:
    return value_s * 1000.0


def _chosen(section: BaseModel, name: str) -> bool:
    """Whether ``name`` was set to something other than its default."""
    field = type(section).model_fields[name]
    return name in section.model_fields_set and getattr(section, name) != field.default


NYU_GHZ = 73.0  # the NYU model's α, β were fitted at 73 GHz
AERIAL_HEIGHT_M = (22.5, 300.0)  # TR 36.777's aerial models: 22.5 m < h_UT <= 300 m


def check_radio(sc: Scenario) -> None:
    """Each channel model within what it was defined for."""
    r, h = sc.radio, sc.uavs.altitude_m
    if r.model == "nyu73" and abs(r.frequency_ghz - NYU_GHZ) > 1e-9:
        raise ConfigError(
            "radio.frequency_ghz",
            f"the nyu73 model was fitted at {NYU_GHZ:g} GHz and has no frequency in it (got "
            f"{r.frequency_ghz:g}): choose radio.model = 'al_hourani', 'tr36777_uma' or 'tr36777_umi'",
        )
    if r.model == "nyu73" and r.los_state == "statistical":
        raise ConfigError(
            "radio.los_state",
            "the nyu73 model has no LoS probability: use 'geometry', or a radio.model that has one "
            "('al_hourani', 'tr36777_uma', 'tr36777_umi')",
        )
    lo, hi = AERIAL_HEIGHT_M
    if r.model.startswith("tr36777") and not lo < h <= hi:
        raise ConfigError(
            "uavs.altitude_m",
            f"TR 36.777's aerial models hold for {lo:g} m < h <= {hi:g} m (got {h:g})",
        )


def check_scenario(sc: Scenario) -> None:
    """Cross-field rules. Raises :class:`ConfigError` naming the key at fault."""
    s = sc.scenario
    if s.duration_s < s.epoch_s:
        raise ConfigError(
            "scenario.duration_s",
            f"must be at least one planning slot, scenario.epoch_s={s.epoch_s} (got {s.duration_s})",
        )
    efficiency = sc.traffic.urllc_rate_bps / sc.radio.bandwidth_hz
    if efficiency > MAX_EFFICIENCY:
        raise ConfigError(
            "traffic.urllc_rate_bps",
            f"needs {efficiency:.3g} bit/s/Hz over radio.bandwidth_hz={sc.radio.bandwidth_hz:g}; above "
            f"{MAX_EFFICIENCY} bit/s/Hz (an SNR of ~{3 * MAX_EFFICIENCY} dB) no link can meet it",
        )
    timing = (("tick_s", s.tick_s), ("epoch_s", s.epoch_s), ("duration_s", s.duration_s))
    for key, value in (*timing, ("warmup_s", s.warmup_s)):
        ms = _to_ms(value)
        if abs(ms - round(ms)) > 1e-6:
            raise ConfigError(f"scenario.{key}", f"must be a whole number of ms (got {value})")
    if not _is_multiple(s.epoch_s, s.tick_s):
        raise ConfigError(
            "scenario.epoch_s",
            f"must be a multiple of scenario.tick_s={s.tick_s} (got {s.epoch_s})",
        )
    if not _is_multiple(s.duration_s, s.epoch_s):
        raise ConfigError(
            "scenario.duration_s",
            f"must be a multiple of scenario.epoch_s={s.epoch_s} (got {s.duration_s})",
        )
    if s.warmup_s > 0 and not _is_multiple(s.warmup_s, s.epoch_s):
        raise ConfigError(
            "scenario.warmup_s", f"must be a multiple of scenario.epoch_s={s.epoch_s} (got {s.warmup_s})"
        )
    if s.warmup_s >= s.duration_s:
        raise ConfigError(
            "scenario.warmup_s",
            f"must be shorter than scenario.duration_s={s.duration_s} (got {s.warmup_s}): "
            "nothing would be measured",
        )
    u, v, b = sc.users, sc.uavs, sc.buildings
    if sc.planner.include_unserved and sc.planner.kind not in ("paper", "exact"):
        raise ConfigError(
            "planner.include_unserved",
            f"applies to the paper and exact planners (planner.kind = {sc.planner.kind!r})",
        )
    if sc.planner.energy_weight > 0 and sc.planner.kind not in ("paper", "exact", "joint"):
        raise ConfigError(
            "planner.energy_weight",
            f"applies to the paper, exact and joint planners (planner.kind = {sc.planner.kind!r})",
        )
    if sc.planner.energy_weight > 0 and sc.uavs.energy.model == "none":
        raise ConfigError("planner.energy_weight", "needs a propulsion model (uavs.energy.model = 'none')")
    if sc.metrics.upper_bound and u.count > BOUND_MAX_USERS:
        raise ConfigError(
            "metrics.upper_bound",
            f"the bound is an exact MILP per epoch, kept to {BOUND_MAX_USERS} users (got {u.count})",
        )
    for key, speed in (
        ("users.speed_mps", u.speed_mps),
        ("users.random_waypoint.min_speed_mps", u.random_waypoint.min_speed_mps),
    ):
        if 0 < speed < MIN_SPEED:  # a leg would take more slots than a float counts
            raise ConfigError(key, f"below {MIN_SPEED} m/s (got {speed:g}): use 0 for users that stand still")
    if u.trace.dims != "auto" and u.trace.format != "bonnmotion" and _chosen(u.trace, "dims"):
        raise ConfigError(
            "users.trace.dims", f"applies to BonnMotion traces (users.trace.format = {u.trace.format!r})"
        )
    if u.mobility == "trace":
        if not u.trace.file:
            raise ConfigError("users.trace.file", "users.mobility = 'trace' needs a trace file")
        if u.trace.format is None:
            raise ConfigError(
                "users.trace.format", f"users.mobility = 'trace' needs one of {', '.join(TRACE_FORMATS)}"
            )
    if u.speed_mps > v.max_speed_mps:
        raise ConfigError(
            "users.speed_mps",
            f"user v_max {u.speed_mps} m/s exceeds UAV V_max uavs.max_speed_mps="
            f"{v.max_speed_mps} m/s (the paper requires v_max <= V_max)",
        )
    check_radio(sc)
    w, h = sc.region.size_m
    if v.base[0] > w or v.base[1] > h:
        raise ConfigError(
            "uavs.base", f"must lie in the region [0, {w:g}] x [0, {h:g}] m (got {list(v.base)})"
        )
    if math.isfinite(v.battery_wh) and v.max_speed_mps == 0:
        raise ConfigError(
            "uavs.battery_wh", "a battery needs UAVs that can fly home: uavs.max_speed_mps is 0"
        )
    if math.isfinite(v.battery_wh) and v.energy.model == "none":
        raise ConfigError(
            "uavs.battery_wh",
            "a battery needs a propulsion model: uavs.energy.model = 'none' never drains it",
        )
    # a default min speed above v_max is clipped to v_max at draw time; an explicit other one is
    # an error (the default's own value, as a log's resolved scenario writes it back, is not)
    rwp = u.random_waypoint
    if rwp.min_speed_mps > u.speed_mps and _chosen(rwp, "min_speed_mps"):
        raise ConfigError(
            "users.random_waypoint.min_speed_mps",
            f"must be <= users.speed_mps={u.speed_mps} (got {u.random_waypoint.min_speed_mps})",
        )
    if u.mobility == "random_waypoint" and u.start == "stationary" and u.speed_mps > 0:
        if min(rwp.min_speed_mps, u.speed_mps) <= 0:
            raise ConfigError(
                "users.random_waypoint.min_speed_mps",
                "random waypoint with a zero minimum speed has no stationary regime (its mean speed "
                "decays to 0): set it > 0, or users.start = 'uniform' to run the transient",
            )
    if u.random_walk.min_speed_mps > u.speed_mps and _chosen(u.random_walk, "min_speed_mps"):
        raise ConfigError(
            "users.random_walk.min_speed_mps",
            f"must be <= users.speed_mps={u.speed_mps} (got {u.random_walk.min_speed_mps})",
        )
    for key, (lo, hi) in (("size_m", b.size_m), ("height_m", b.height_m)):
        if lo > hi:
            raise ConfigError(f"buildings.{key}", f"range is [min, max] with min <= max (got {[lo, hi]})")
    if b.kind == "random" and b.count > 0 and b.size_m[0] <= 0:
        raise ConfigError("buildings.size_m", f"building sides must be > 0 (got {list(b.size_m)})")
    if b.kind == "file" and not b.file:
        raise ConfigError("buildings.file", "kind = 'file' needs a GeoJSON path")
    if b.kind != "none" and b.count > 0 and not b.two_d and b.kind != "file":
        if b.height_m[0] <= 0:
            raise ConfigError("buildings.height_m", f"heights must be > 0 (got {list(b.height_m)})")
        if v.altitude_m <= b.height_m[1]:
            raise ConfigError(
                "uavs.altitude_m",
                f"UAVs fly above every building: altitude {v.altitude_m} m is not above the "
                f"tallest possible building (buildings.height_m max {b.height_m[1]} m)",
            )
    if v.altitude_m <= u.height_m:
        raise ConfigError(
            "uavs.altitude_m", f"must be above users.height_m={u.height_m} (got {v.altitude_m})"
        )
    if v.placement == "hotspots" and u.placement != "hotspots":
        raise ConfigError("uavs.placement", "'hotspots' needs users.placement = 'hotspots'")
    width, height = sc.region.size_m
    if u.placement == "hotspots" and 2 * u.hotspot_radius_m > min(width, height):
        raise ConfigError(
            "users.hotspot_radius_m",
            f"a hotspot of radius {u.hotspot_radius_m} m does not fit the {width} x {height} m region",
        )
    if b.kind == "manhattan" and b.count > 0:
        m = b.manhattan
        nx = int((width - m.street_m) // (m.block_m + m.street_m))
        ny = int((height - m.street_m) // (m.block_m + m.street_m))
        if b.count > max(nx, 0) * max(ny, 0):
            raise ConfigError(
                "buildings.count",
                f"a Manhattan grid of {m.block_m} m blocks and {m.street_m} m streets has "
                f"{max(nx, 0) * max(ny, 0)} blocks in {width} x {height} m (got {b.count})",
            )
    # Users need room: a hexagonal packing at min_separation_m over the free area.
    if u.count > 0 and u.min_separation_m > 0:
        area = width * height
        if u.placement == "hotspots":
            area = min(area, u.hotspots * math.pi * u.hotspot_radius_m**2)
        per_user = math.sqrt(3) / 2 * u.min_separation_m**2
        if u.count * per_user > area:
            raise ConfigError(
                "users.count",
                f"{u.count} users at users.min_separation_m={u.min_separation_m} m do not fit "
                f"in {area:.0f} m^2",
            )
