"""The parameter tree of one virtual fish, validated on construction.

Every parameter the paper names is a field here. Each field carries its range, unit,
label and description as metadata, so the presets, the command line and the Blender
panel all read one table. Angles are in degrees (the paper writes theta = 90 + R(a)).
"""

from __future__ import annotations

import json
import math
from dataclasses import MISSING, dataclass, field, fields
from functools import lru_cache
from pathlib import Path
from typing import Any

MODULES = ("accelerate", "glide", "cruise", "brake")  # the four motion modules
MODES = ("free", "target")  # swimming modes: free, or oriented to a target
ACCELERATE, GLIDE, CRUISE, BRAKE = range(len(MODULES))  # their codes, the only definition
FREE, TARGET = range(len(MODES))
MAX_PRESET_BYTES = 256 * 1024


class ParamError(ValueError):
    """A parameter or preset that cannot be used; the message names the field."""


def p(default: float, lo: float, hi: float, unit: str, label: str, doc: str, *,
      integer: bool = False, flag: bool = False) -> Any:
    """A scalar parameter field with its range and documentation."""
    meta = {"lo": lo, "hi": hi, "unit": unit, "label": label, "doc": doc,
            "integer": integer, "flag": flag}
    return field(default=default, metadata=meta)


def matrix(default: tuple, label: str, doc: str) -> Any:
    """A 4x4 row-stochastic transition matrix field (rows/cols: MODULES order)."""
    meta = {"matrix": True, "label": label, "doc": doc, "unit": ""}
    return field(default=default, metadata=meta)


_FREE = ((0.30, 0.30, 0.30, 0.10),
         (0.35, 0.35, 0.20, 0.10),
         (0.30, 0.30, 0.30, 0.10),
         (0.40, 0.30, 0.20, 0.10))
_TARGET = ((0.60, 0.10, 0.25, 0.05),
           (0.60, 0.10, 0.25, 0.05),
           (0.55, 0.10, 0.30, 0.05),
           (0.70, 0.10, 0.15, 0.05))


class _Group:
    """Validates every field on construction; the group key is the class name."""

    def __post_init__(self) -> None:
        _validate_group(type(self).__name__.lower(), self)


@dataclass(frozen=True)
class Selection(_Group):
    """Stage 1: the Markov chain over the four motion modules (paper 3.2)."""

    decision_interval: float = p(0.25, 0.005, 10.0, "s", "Decision Interval",
                                 "Time between two module selections of the Markov chain "
                                 "(the mean time, with a rhythm variety)")
    interval_cv: float = p(0.0, 0.0, 2.0, "", "Rhythm Variety",
                           "Burst-and-coast rhythm (B2): each decision interval is drawn "
                           "log-normal with the decision interval as its mean and this "
                           "coefficient of variation, so bursts come in a loose beat "
                           "rather than at a Markov chain's random (geometric) spacing; "
                           "0 = every interval the same, as the paper")
    free_matrix: tuple = matrix(_FREE, "Free Swimming",
                                "Transition probabilities p(next given current) in free swimming")
    target_matrix: tuple = matrix(_TARGET, "Target-Oriented",
                                  "Transition probabilities while a wall or food is "
                                  "remembered (target-oriented swimming)")


@dataclass(frozen=True)
class Accelerate(_Group):
    """Accelerate module: a random force in local spherical coordinates (3.3.1)."""

    force: float = p(0.004, 0.0, 10.0, "N", "Force",
                     "Magnitude |F| of the force drawn at each acceleration (eqs. 5-7)")
    a_theta: float = p(10.0, 0.0, 89.0, "deg", "Pitch Variety a_theta",
                       "theta = 90 + R(a_theta): spread of the force's vertical angle; "
                       "larger pitches the fish up and down more (eq. 3)")
    a_phi: float = p(25.0, 0.0, 89.0, "deg", "Turn Variety a_phi",
                     "phi = 90 + R(a_phi): spread of the force's lateral angle; larger "
                     "gives more varied turning (eq. 4, acts on yaw by eq. 9)")
    mass: float = p(0.005, 1e-5, 100.0, "kg", "Mass",
                    "Mass m of the fish: a = F_forward / m (eq. 8)")
    body_radius: float = p(0.05, 1e-4, 10.0, "m", "Body Radius",
                           "Radius r in the moment of inertia I = m r^2 (eq. 9); larger "
                           "turns more slowly")
    pulse_time: float = p(0.0, 0.0, 2.0, "s", "Thrust Pulse",
                          "Burst-and-coast swimming: the force of eqs. 5-9 acts only for "
                          "this long after each accelerate decision, then stops for the "
                          "rest of the interval, so a burst is brief and sharp and the "
                          "fish coasts with glide drag (the pulse fades in and out over the "
                          "ramp time, at most the pulse, and keeps its impulse F x pulse). "
                          "Keep the pulse and its fade within the decision interval (0 = "
                          "the whole interval, as the paper)")
    force_cv: float = p(0.0, 0.0, 2.0, "", "Burst Variety",
                        "Each accelerate decision draws its force |F| log-normal, mean "
                        "the force and this coefficient of variation, so bursts differ "
                        "in strength as well as direction (B3; 0 = every burst the force)")
    coast_time: float = p(0.0, 0.0, 10.0, "s", "Coast Time",
                          "With a thrust pulse: the accelerate module's speed decays "
                          "exponentially with this time constant (u <- u exp(-dt / tau)) "
                          "instead of under the glide's drag, whose u^2 law and explicit "
                          "step (eq. 13) cut a tall burst short (R4; 0 = the glide's drag)")
    coast_power: float = p(0.0, 0.0, 3.0, "", "Coast Power",
                           "With a coast time: the coast slows as the fish does, du/dt = "
                           "-(u / tau)(u / u_peak)^m with u_peak the burst's top speed, so "
                           "it flattens out instead of running down to a stop (R5; 0 = "
                           "exponential, 1 = u_peak / (1 + t / tau); zebrafish about 0.7)")
    turn_lead: float = p(0.0, 0.0, 1.0, "s", "Turn First",
                         "With a thrust pulse: the torque of eq. 9 acts alone for this "
                         "long at each accelerate decision, then the thrust pulse follows "
                         "(a zebrafish turns, then pushes; T2). Keep lead, pulse and fade "
                         "within the decision interval (0 = turn and thrust together)")
    turn_force: float = p(0.0, 0.0, 10.0, "N", "Turn Force",
                          "With a turn lead: the force whose torque turns the fish during "
                          "the lead (eqs. 5-6, 9), apart from the push's, so a fish can "
                          "push hard and still turn gently (T2; 0 = the force). Scaled "
                          "by the individual variety as the force is")
    turn_settle: float = p(0.0, 0.0, 2.0, "s", "Turn Settle",
                           "With a thrust pulse: once the torque has faded, the turn rate "
                           "decays with this time constant, so the fish straightens and "
                           "coasts on its new heading (T3; 0 = the turn rate holds, as "
                           "the paper's accelerate module has no drag)")


@dataclass(frozen=True)
class Glide(_Group):
    """Glide module: natural deceleration by drag, D = C_D rho u^2 S / 2 (3.3.2)."""

    c_d: float = p(0.5, 0.0, 10.0, "", "Drag Coefficient C_D",
                   "Drag coefficient C_D of eq. 12")
    rho: float = p(1000.0, 1.0, 2000.0, "kg/m^3", "Water Density rho",
                   "Density of the water in eq. 12")
    area_v: float = p(0.4, 0.0, 100.0, "m^2", "Area S (translation)",
                      "Representative area S for translational drag D_v. Eq. 13 applies "
                      "D as a per-second decay rate of the speed, so S sets how fast a "
                      "glide slows down")
    area_w: float = p(0.0006, 0.0, 100.0, "m^2", "Area S (rotation)",
                      "Representative area S for rotational drag D_w (eq. 14), from the "
                      "angular speed")
    rest_speed: float = p(0.0, 0.0, 1.0, "m/s", "Rest Speed",
                          "B1: bout and rest. A fish that glides, cruises or brakes "
                          "slower than this stops and rests (no speed, no turn) until "
                          "its next accelerate decision, as zebrafish larvae swim in "
                          "discrete bouts (0 = off: the glide only slows)")


@dataclass(frozen=True)
class Brake(_Group):
    """Brake module: intentional deceleration, B times the drag (3.3.4)."""

    b_v: float = p(8.0, 0.0, 1000.0, "x", "Brake B_v",
                   "Multiplier of the translational drag while braking (eq. 15)")
    b_w: float = p(4.0, 0.0, 1000.0, "x", "Brake B_w",
                   "Multiplier of the rotational drag while braking (eq. 16)")


@dataclass(frozen=True)
class Senses(_Group):
    """Vision and the virtual sensory memory (section 4, layers 1-2)."""

    fov: float = p(300.0, 1.0, 360.0, "deg", "Field of View",
                   "Full angle of the field of view around the forward axis")
    view_range: float = p(0.15, 0.0, 100.0, "m", "View Range",
                          "How far the fish sees walls and food")
    memory_time: float = p(1.0, 0.0, 60.0, "s", "Memory Time",
                           "How long a wall or food stays the target after it was last "
                           "seen (target-oriented swimming while remembered)")
    max_steer: float = p(75.0, 0.0, 89.0, "deg", "Max Steer Angle",
                         "Largest angle between the force and the forward axis when the "
                         "force is aimed at a target")
    steer_lead: float = p(0.25, 0.0, 5.0, "s", "Steer Lead",
                          "Aim correction for the current turn rate (time the fish looks "
                          "ahead); damps overshoot when aiming at a target")
    counter_steer: float = p(1.0, 0.0, 1.0, "", "Counter-Steer",
                             "T4: share of the steer lead's correction that may turn the "
                             "steer past zero, steering back against the current turn (1: "
                             "all of it; 0: the lead only stops the steer, so a quick fish "
                             "does not dither at the glass; fits of beating wall-followers "
                             "use 0)")
    eat_distance: float = p(0.015, 0.0, 1.0, "m", "Eat Distance",
                            "Food closer than this to the fish's head is eaten (its snap reach)")


@dataclass(frozen=True)
class Posture(_Group):
    """Balance sense and posture control bias on theta (section 4, layer 3)."""

    posture_bias: float = p(1.0, 0.0, 10.0, "deg/deg", "Posture Bias",
                            "theta is biased by this times the current pitch, so the "
                            "force levels the body (0 = no balance control)")
    max_pitch: float = p(60.0, 1.0, 85.0, "deg", "Max Pitch",
                         "Physical limit of the pitch angle")


@dataclass(frozen=True)
class Actuator(_Group):
    """Physical constraints of the virtual actuator (section 4, layers 1 and 4)."""

    max_speed: float = p(0.20, 0.0, 100.0, "m/s", "Max Speed", "Maximum swimming speed")
    max_angular_speed: float = p(5.0, 0.0, 100.0, "rad/s", "Max Angular Speed",
                                 "Maximum angular speed (pitch and yaw together)")
    ramp_time: float = p(0.1, 0.0, 2.0, "s", "Ramp Time",
                         "Thrust and drag on the speed change over this time when the "
                         "module changes: they blend linearly from the old module's values "
                         "to the new one's, so no change happens in one step (each module "
                         "keeps its impulse, shifted by half the ramp; turning switches as "
                         "in the paper). Use at least half a tail "
                         "beat at top speed (k L / 2U, about 0.1 s for a 6.5 cm fish) and "
                         "enough that a brake from full speed takes 0.1 s or more to halve "
                         "the speed, although eqs. 12-16 let drag grow with u^2 (0 = "
                         "instant, as the paper)")
    turn_jitter: float = p(0.0, 0.0, 5.0, "rad/s", "Turn Jitter",
                           "J1: sd of a small yaw rate that wanders on its own "
                           "(an Ornstein-Uhlenbeck process from each fish's random "
                           "stream), so that no fish swims dead straight (0 = off)")
    jitter_time: float = p(0.25, 0.01, 10.0, "s", "Jitter Time",
                           "J1: correlation time of the turn jitter's yaw rate")


@dataclass(frozen=True)
class Fin(_Group):
    """Output layer: the caudal fin beat, eqs. 2, 17 and 18."""

    body_length: float = p(0.065, 0.001, 10.0, "m", "Body Length",
                           "Body length L of eq. 2")
    stride: float = p(0.6, 0.01, 10.0, "BL", "Stride k",
                      "Distance per tail beat in body lengths (k of U = k F L); the tail "
                      "beats at F = U / (k L)")
    fin_max_angle: float = p(25.0, 0.0, 90.0, "deg", "Max Fin Angle",
                             "theta_Fmax of eq. 18")
    surge_ripple: float = p(0.0, 0.0, 0.9, "", "Surge Ripple",
                            "U1: the body's speed oscillates at twice the tail-beat "
                            "frequency, u (1 + r sin 2 phi) with phi the fin's phase of "
                            "eq. 17 (two thrust pulses per beat), as a share r of the "
                            "speed; the distance swum per beat is unchanged (0 = off)")


@dataclass(frozen=True)
class Individual(_Group):
    """Individual differences between fish sharing a preset."""

    variety: float = p(0.0, 0.0, 0.5, "", "Variety",
                       "Each fish scales force, mass, speeds, turn variety and size by "
                       "its own factor in [1 - v, 1 + v]")


@dataclass(frozen=True)
class Schooling(_Group):
    """Beyond the paper: neighbours bias the force direction (off when weights are 0)."""

    separation: float = p(0.0, 0.0, 10.0, "", "Separation",
                          "Weight of steering away from close neighbours; above 0 it also "
                          "keeps fish at least Min Distance apart")
    alignment: float = p(0.0, 0.0, 10.0, "", "Alignment",
                         "Weight of turning to the neighbours' mean heading")
    attraction: float = p(0.0, 0.0, 10.0, "", "Attraction",
                          "Weight of swimming toward the neighbours' centre")
    neighbour_range: float = p(0.15, 0.0, 10.0, "m", "Neighbour Range",
                               "How far a fish sees its neighbours (within its field of "
                               "view)")
    min_distance: float = p(0.35, 0.0, 5.0, "BL", "Min Distance",
                            "Smallest distance between two fish centres, in body lengths, "
                            "held when Separation is above 0")
    topological_k: int = p(0, 0, 50, "fish", "Topological Neighbours k",
                             "Each fish heeds only its k nearest neighbours within range "
                             "(topological rule: k = 6-7 in starling flocks, Ballerini et "
                             "al. 2008), found on a grid; 0 = every neighbour in range "
                             "counts (metric rule)", integer=True)
    repick_time: float = p(0.25, 0.0, 5.0, "s", "Neighbour Re-pick Time",
                           "With the topological rule: how often each fish picks anew which "
                           "k fish are its nearest; their positions and headings are read at "
                           "every sensing step (0 = re-pick at every sensing step)")


@dataclass(frozen=True)
class Obstacle(_Group):
    """Beyond the paper: obstacles are seen like walls and never entered."""

    clearance: float = p(0.3, 0.0, 5.0, "BL", "Clearance",
                         "Closest a fish centre comes to an obstacle surface, in body "
                         "lengths")


@dataclass(frozen=True)
class Startle(_Group):
    """Beyond the paper: flight from a predator, or a spontaneous fright (S1), with a
    fast-start burst."""

    distance: float = p(0.0, 0.0, 100.0, "m", "Startle Distance",
                        "A predator closer than this startles the fish (0 = off)")
    boost: float = p(3.0, 1.0, 20.0, "x", "Burst Force",
                     "Force multiplier of the fast-start burst and the flight")
    speed_boost: float = p(2.0, 1.0, 10.0, "x", "Flight Speed",
                           "Max speed multiplier while fleeing")
    calm_time: float = p(2.0, 0.01, 60.0, "s", "Calm Time",
                         "Time constant of calming down once the predator is out of range")
    rate: float = p(0.0, 0.0, 10.0, "1/s", "Spontaneous Startles",
                    "Startles per second a fish makes on its own, needing no "
                    "predator; it flees a random way (0 = off)")


@dataclass(frozen=True)
class Goal(_Group):
    """Beyond the paper: a goal point the school drifts toward, loosely."""

    weight: float = p(0.0, 0.0, 1.0, "", "Goal Weight",
                      "Share of each free-swimming force aimed at the goal (0 = off)")
    radius: float = p(0.1, 0.0, 100.0, "m", "Goal Radius",
                      "Within this distance of the goal the fish no longer drift to it")


@dataclass(frozen=True)
class Body(_Group):
    """Beyond the paper: body bending, banking and pectoral fins (output only)."""

    spine_amplitude: float = p(0.0, 0.0, 45.0, "deg", "Spine Wave",
                               "Bend of the rearmost spine bone in the travelling wave "
                               "that drives the tail beat (0 = stiff body)")
    wave_lag: float = p(0.6, 0.0, 3.14, "rad", "Wave Lag",
                        "Phase lag of the body wave from one spine bone to the next "
                        "toward the tail")
    turn_bend: float = p(0.0, 0.0, 45.0, "deg/(rad/s)", "Turn Bend",
                         "How much the body curves into a turn per unit yaw rate")
    head_yaw: float = p(0.3, 0.0, 1.0, "", "Head Counter-Yaw",
                        "Head yaw against the tail, as a share of the front spine bend")
    bank: float = p(0.0, 0.0, 30.0, "deg/(rad/s)", "Bank",
                    "Roll into turns per unit yaw rate (changes the keyed rotation)")
    pectoral_amplitude: float = p(0.0, 0.0, 90.0, "deg", "Pectoral Beat",
                                  "Pectoral fin beat while gliding, hovering and braking "
                                  "(0 = off)")
    pectoral_frequency: float = p(3.0, 0.0, 20.0, "Hz", "Pectoral Frequency",
                                  "Pectoral fin beat frequency")
    pectoral_flare: float = p(40.0, 0.0, 90.0, "deg", "Pectoral Flare",
                              "Extra spread of the pectoral fins while braking")


@dataclass(frozen=True)
class Collision(_Group):
    """Beyond the paper: bodies are capsules that fish steer around and never enter."""

    thickness: float = p(0.25, 0.0, 1.0, "BL", "Body Thickness",
                         "Body thickness as a share of the body length: the body is a "
                         "capsule of the fish's length and this diameter, which other fish "
                         "steer around and a hard constraint keeps them out of (0 = no "
                         "body: fish pass through each other)")
    avoidance: float = p(1.0, 0.0, 10.0, "", "Avoidance",
                         "Weight of steering past the bodies ahead (beside, above or below, "
                         "to the freer side) while accelerating (0 = no steering; the hard "
                         "constraint still holds)")
    avoid_reach: float = p(2.0, 0.0, 20.0, "BL", "Avoidance Reach",
                           "How far ahead, body surface to body surface, a fish steers "
                           "around other bodies, in body lengths (also limited by the view "
                           "range)")
    reaction_time: float = p(0.1, 0.0, 1.0, "s", "Reaction Time",
                             "How often a fish looks anew at the bodies around it and at "
                             "the glass, bottom and depth it keeps to: the visual latency "
                             "of fish, about 50-100 ms (e.g. Domenici 2010, J. Exp. Zool. "
                             "313A); between looks it steers by the last one (0 = every "
                             "sensing step)")
    max_slip: float = p(15.0, 0.0, 90.0, "deg", "Max Slip",
                        "Largest angle between a fish's body axis and its motion once a "
                        "hard constraint (another body, the glass, the minimum distance) "
                        "has pushed it: a push that would slide it further sideways turns "
                        "it toward where it goes (0 = off: pushes slide fish sideways)")


@dataclass(frozen=True)
class Habitat(_Group):
    """Beyond the paper: where in the tank a fish likes to be (off when zero)."""

    wall_distance: float = p(0.0, 0.0, 20.0, "BL", "Wall Distance",
                             "Preferred distance from the fish centre to the glass, in body "
                             "lengths: a fish that sees the glass swims along it at this "
                             "distance instead of turning away at view range (0 = off)")
    wall_weight: float = p(0.5, 0.0, 10.0, "", "Wall Following",
                           "Weight of swimming along the glass at the wall distance")
    wall_brake: float = p(0.0, 0.0, 5.0, "s", "Glass Brake Time",
                          "A fish near the glass swims toward it no faster than it can "
                          "stop in this time before touching it (pectoral braking), so a "
                          "wall-follower is not held by the tank walls (0 = off)")
    depth_centre: float = p(0.5, 0.0, 1.0, "H", "Depth Band Centre",
                            "Centre of the preferred depth band, as a share of the tank "
                            "height from the bottom (0 = bottom, 1 = surface)")
    depth_width: float = p(0.0, 0.0, 1.0, "H", "Depth Band Width",
                           "Width of the preferred depth band, as a share of the tank "
                           "height; outside it the fish climbs or dives back (0 = off)")
    depth_weight: float = p(0.5, 0.0, 10.0, "", "Depth Band Weight",
                            "Weight of returning to the depth band")
    bottom_affinity: float = p(0.0, 0.0, 10.0, "", "Bottom Affinity",
                               "Weight of the pull down to the sand: the fish descends and "
                               "swims along the bottom about one body length above it "
                               "(0 = off)")
    cover_affinity: float = p(0.0, 0.0, 10.0, "", "Cover Affinity",
                              "Weight of the pull toward rocks and other obstacles: the fish "
                              "approaches and swims around them about one body length from "
                              "their surface (0 = off)")


GROUPS: dict[str, type] = {
    "selection": Selection, "accelerate": Accelerate, "glide": Glide, "brake": Brake,
    "senses": Senses, "posture": Posture, "actuator": Actuator, "fin": Fin,
    "individual": Individual, "schooling": Schooling, "obstacle": Obstacle,
    "startle": Startle, "goal": Goal, "body": Body, "collision": Collision,
    "habitat": Habitat,
}


def _check_scalar(where: str, f, value: Any) -> float | int:
    meta = f.metadata
    if isinstance(value, bool) and not meta["flag"]:
        raise ParamError(f"{where} = {value!r}: expected a number, got a boolean")
    if not isinstance(value, (int, float)):
        raise ParamError(f"{where} = {value!r}: expected a number")
    value = float(value)
    lo, hi, unit = meta["lo"], meta["hi"], meta["unit"]
    if not math.isfinite(value) or not lo <= value <= hi:
        raise ParamError(f"{where} = {value!r}: must be a finite number in "
                         f"[{lo:g}, {hi:g}] {unit}".rstrip())
    if meta["integer"]:
        if value != int(value):
            raise ParamError(f"{where} = {value!r}: must be a whole number")
        return int(value)
    return value


def _check_matrix(where: str, value: Any) -> tuple:
    if (not isinstance(value, (list, tuple)) or len(value) != 4
            or any(not isinstance(r, (list, tuple)) or len(r) != 4 for r in value)):
        raise ParamError(f"{where}: must be a 4x4 list of rows (order {', '.join(MODULES)})")
    rows = []
    for i, row in enumerate(value):
        for j, x in enumerate(row):
            if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
                raise ParamError(f"{where}[{i}][{j}] = {x!r}: must be a finite number")
            if x < 0:
                raise ParamError(f"{where}[{i}][{j}] = {x!r}: probabilities cannot be "
                                 "negative")
        total = math.fsum(row)
        if abs(total - 1.0) > 1e-6:
            raise ParamError(f"{where} row {i} ({MODULES[i]}) sums to {total:.6g}, not 1: "
                             "make each row's probabilities add up to 1")
        rows.append(tuple(float(x) for x in row))
    return tuple(rows)


def _validate_group(name: str, obj: Any) -> None:
    for f in fields(obj):
        where = f"{name}.{f.name}"
        value = getattr(obj, f.name)
        if f.metadata.get("matrix"):
            object.__setattr__(obj, f.name, _check_matrix(where, value))
        else:
            object.__setattr__(obj, f.name, _check_scalar(where, f, value))


@dataclass(frozen=True)
class FishParams:
    """All parameters of one virtual fish (one preset)."""

    name: str = "Custom"
    description: str = ""
    selection: Selection = field(default_factory=Selection)
    accelerate: Accelerate = field(default_factory=Accelerate)
    glide: Glide = field(default_factory=Glide)
    brake: Brake = field(default_factory=Brake)
    senses: Senses = field(default_factory=Senses)
    posture: Posture = field(default_factory=Posture)
    actuator: Actuator = field(default_factory=Actuator)
    fin: Fin = field(default_factory=Fin)
    individual: Individual = field(default_factory=Individual)
    schooling: Schooling = field(default_factory=Schooling)
    obstacle: Obstacle = field(default_factory=Obstacle)
    startle: Startle = field(default_factory=Startle)
    goal: Goal = field(default_factory=Goal)
    body: Body = field(default_factory=Body)
    collision: Collision = field(default_factory=Collision)
    habitat: Habitat = field(default_factory=Habitat)

    def __post_init__(self) -> None:
        for attr in ("name", "description"):
            if not isinstance(getattr(self, attr), str):
                raise ParamError(f"{attr} = {getattr(self, attr)!r}: must be text")
        for gname, cls in GROUPS.items():
            if not isinstance(getattr(self, gname), cls):
                raise ParamError(f"{gname}: must be a {cls.__name__} group")

    def to_dict(self) -> dict:
        """Plain nested dict (matrices as nested lists), as written to JSON."""
        d: dict = {"name": self.name, "description": self.description}
        for gname in GROUPS:
            d[gname] = {k: [list(r) for r in v] if isinstance(v, tuple) else v
                        for k, v in vars(getattr(self, gname)).items()}
        return d

    @classmethod
    def from_dict(cls, data: Any) -> FishParams:
        """Build from a nested dict; unknown keys are errors, missing keys defaults."""
        if not isinstance(data, dict):
            raise ParamError("preset: the top level must be a JSON object")
        unknown = set(data) - {"name", "description", *GROUPS}
        if unknown:
            raise ParamError(f"preset: unknown key(s) {sorted(unknown)}; allowed: "
                             f"name, description, {', '.join(GROUPS)}")
        kwargs: dict[str, Any] = {k: data[k] for k in ("name", "description") if k in data}
        for gname, gcls in GROUPS.items():
            g = data.get(gname, {})
            if not isinstance(g, dict):
                raise ParamError(f"{gname}: must be a JSON object of parameters")
            names = {f.name for f in fields(gcls)}
            bad = set(g) - names
            if bad:
                raise ParamError(f"{gname}: unknown key(s) {sorted(bad)}; allowed: "
                                 f"{', '.join(sorted(names))}")
            kwargs[gname] = gcls(**g)
        return cls(**kwargs)

    def replace(self, group: str, **changes: Any) -> FishParams:
        """A copy with some fields of one group changed (validated)."""
        d = self.to_dict()
        d[group].update(changes)
        return FishParams.from_dict(d)


def param_table() -> list[tuple[str, str, Any, dict]]:
    """(group, name, default, metadata) for every parameter, in panel order."""
    return [(g, name, default, dict(meta)) for g, name, default, meta in _param_rows()]


@lru_cache(maxsize=1)
def _param_rows() -> tuple:
    rows = []
    for gname, gcls in GROUPS.items():
        for f in fields(gcls):
            default = f.default if f.default is not MISSING else f.default_factory()
            rows.append((gname, f.name, default, dict(f.metadata)))
    return tuple(rows)


# --- presets -------------------------------------------------------------------------

def preset_dirs() -> list[Path]:
    """Shipped preset folders: inside the installed extension, or the repo root."""
    here = Path(__file__).resolve().parent.parent
    return [d for d in (here / "presets", here.parent / "presets") if d.is_dir()]


def list_presets() -> dict[str, Path]:
    """Shipped preset names (file stems) mapped to their files."""
    out: dict[str, Path] = {}
    for d in reversed(preset_dirs()):
        for f in sorted(d.glob("*.json")):
            out[f.stem] = f
    return out


def parse_preset(text: str | bytes, source: str = "preset") -> FishParams:
    """Parse preset JSON text as data only; any problem raises ParamError."""
    if len(text) > MAX_PRESET_BYTES:
        raise ParamError(f"{source}: {len(text)} bytes is too large for a preset "
                         f"(limit {MAX_PRESET_BYTES // 1024} KiB)")
    if isinstance(text, bytes):
        try:
            text = text.decode("utf-8")
        except UnicodeDecodeError as e:
            raise ParamError(f"{source}: not UTF-8 text ({e.reason})") from None
    try:
        data = json.loads(text, parse_constant=_reject_constant)
    except (json.JSONDecodeError, RecursionError) as e:
        raise ParamError(f"{source}: not valid JSON ({e})") from None
    try:
        return FishParams.from_dict(data)
    except TypeError as e:  # e.g. a dataclass given an odd argument
        raise ParamError(f"{source}: {e}") from None
    except ParamError as e:
        raise ParamError(f"{source}: {e}") from None


def _reject_constant(name: str) -> float:
    raise ParamError(f"{name} is not allowed in a preset: use a finite number")


def load_preset(name_or_path: str | Path) -> FishParams:
    """Load a shipped preset by name (e.g. 'p4') or any preset file by path."""
    path = Path(name_or_path)
    shipped = list_presets()
    if str(name_or_path) in shipped and not path.is_file():
        path = shipped[str(name_or_path)]
    if not path.is_file():
        raise ParamError(f"preset {str(name_or_path)!r} not found: give a file path or one "
                         f"of {', '.join(sorted(shipped)) or '(none shipped)'}")
    if path.stat().st_size > MAX_PRESET_BYTES:
        raise ParamError(f"{path.name}: {path.stat().st_size} bytes is too large for a "
                         f"preset (limit {MAX_PRESET_BYTES // 1024} KiB)")
    return parse_preset(path.read_bytes(), path.name)


def save_preset(params: FishParams, path: str | Path) -> Path:
    """Write params as a JSON preset file."""
    path = Path(path)
    path.write_text(json.dumps(params.to_dict(), indent=2) + "\n", encoding="utf-8")
    return path
