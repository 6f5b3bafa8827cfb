"""Writes presets/*.json: the paper's P1-P4, the Sapphire devil and species presets.

Run with any Python that has numpy: ``python tools/make_presets.py``.
Importing it builds the presets without writing them (the tests read ``PRESETS``).
"""

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from lifefish_addon.core.params import FishParams, save_preset  # noqa: E402


def mk(name: str, desc: str, **groups) -> FishParams:
    """A preset from the defaults (a ~6.5 cm fish in a 90 cm tank) with group overrides."""
    d = FishParams().to_dict()
    d["name"], d["description"] = name, desc
    for g, kv in groups.items():
        d[g].update(kv)
    return FishParams.from_dict(d)


# Rows/columns: accelerate, glide, cruise, brake.
CALM_FREE = [[0.15, 0.35, 0.50, 0.00], [0.20, 0.30, 0.50, 0.00],
             [0.15, 0.35, 0.50, 0.00], [0.20, 0.30, 0.50, 0.00]]
CALM_TARGET = [[0.70, 0.05, 0.10, 0.15]] * 4
BURST_FREE = [[0.30, 0.35, 0.15, 0.20], [0.30, 0.35, 0.15, 0.20],
              [0.30, 0.30, 0.20, 0.20], [0.45, 0.30, 0.10, 0.15]]
BURST_TARGET = [[0.65, 0.05, 0.10, 0.20], [0.65, 0.05, 0.10, 0.20],
                [0.65, 0.05, 0.10, 0.20], [0.70, 0.05, 0.10, 0.15]]
CALM = {"selection": {"free_matrix": CALM_FREE, "target_matrix": CALM_TARGET},
        "brake": {"b_v": 2.0, "b_w": 2.0}}
BURST = {"selection": {"free_matrix": BURST_FREE, "target_matrix": BURST_TARGET},
         "brake": {"b_v": 4.0, "b_w": 4.0}}
STRAIGHT, CALM_TURNS = {"a_theta": 3.0, "a_phi": 1.0}, {"a_theta": 10.0, "a_phi": 60.0}
BODY = {"spine_amplitude": 12.0, "wave_lag": 0.7, "turn_bend": 4.0, "head_yaw": 0.3,
        "bank": 4.0, "pectoral_amplitude": 30.0, "pectoral_frequency": 3.0,
        "pectoral_flare": 40.0}
VIDELER = "Speeds after Videler, Fish Swimming (1993)"
# Bodies (issue 11): a capsule of the fish's length and this diameter in body lengths,
# between the body's width and depth; avoided ahead out to 2 BL; thrust and drag ramp
# over at least half a tail beat at top speed (k L / 2U) and so that a brake from full
# speed takes 0.1 s or more to halve the speed (tests/core/test_ramps.py checks both).
# A trial wiring gave P4's acceleration skewness -0.04 / -0.05 / -0.06 at 24 / 30 /
# 60 fps with 0.1 s (paper: -0.055), +0.27 with 0.15 s and +0.43 with 0.2 s.
RAMP = 0.1  # s: half a tail beat of a 6.5 cm fish at 0.2 m/s (0.6 x 0.065 / 0.4)


def body(thickness: float) -> dict:
    """Collision avoidance on, with the species' body thickness; pushed fish turn (C7)."""
    return {"thickness": thickness, "avoidance": 1.0, "avoid_reach": 2.0, "max_slip": 15.0}


PAPER_BODY = {"collision": body(0.25)}  # the 0.2-0.4 BL, a mid value
TOPOLOGICAL = 7  # neighbours heeded in a school (Ballerini et al. 2008: 6-7, starlings)

PRESETS = {
    "p1": mk("P1", "Paper pattern 1: no sudden speed changes, no complex turns; turns "
             "only at the walls and shuttles across the tank.",
             **CALM, accelerate={"force": 0.0009, **STRAIGHT}, **PAPER_BODY,
             actuator={"ramp_time": RAMP}),
    "p2": mk("P2", "Paper pattern 2: no sudden speed changes, but complex turns: changes "
             "direction often, not only at walls.",
             **CALM, accelerate={"force": 0.0009, **CALM_TURNS, "body_radius": 0.022},
             **PAPER_BODY, actuator={"ramp_time": RAMP}),
    "p3": mk("P3", "Paper pattern 3: sudden accelerations and stops, no complex turns.",
             **BURST, accelerate={"force": 0.004, **STRAIGHT}, **PAPER_BODY,
             actuator={"ramp_time": RAMP}),
    "p4": mk("P4", "Paper pattern 4: sudden accelerations and stops with complex turns; "
             "rated most life-like.",
             **BURST, accelerate={"force": 0.004, "a_theta": 10.0, "a_phi": 40.0},
             **PAPER_BODY, actuator={"ramp_time": RAMP}),
    "sapphire_devil": mk(
        "Sapphire Devil", "Chrysiptera cyanea, about 6.5 cm: moves like P4 (bursts, stops "
        "and varied turns) with small individual differences, a bending body and "
        "pectoral fins. Territorial damselfish: no schooling. Lives in clear lagoons and "
        "reef flats at 0-10 m, sheltering among coral and rubble (FishBase), so it keeps "
        "to the lower part of the tank, near the rocks and along the glass; deep-bodied "
        "(capsule 0.25 BL thick).",
        **BURST, accelerate={"force": 0.004, "a_theta": 10.0, "a_phi": 40.0},
        individual={"variety": 0.15}, body=BODY, collision=body(0.25),
        actuator={"ramp_time": RAMP},
        habitat={"wall_distance": 1.0, "wall_weight": 0.5, "wall_brake": 0.8,
                 "depth_centre": 0.4, "depth_width": 0.8, "depth_weight": 0.5,
                 "cover_affinity": 0.5}),
    "neon_tetra": mk(
        "Neon Tetra", "Paracheirodon innesi, about 3 cm total length (FishBase: 2.2 cm "
        "standard length). A tight school: separation, alignment and attraction on. "
        f"Cruising 1-3 body lengths/s, bursts near 10 BL/s, small characins. {VIDELER}. "
        "A mid-level swimmer (Wikipedia, Neon tetra: 'mid-level feeders'), so a depth "
        "band round the middle of the tank; brakes for the glass (it does not ram it); "
        "slender (capsule 0.18 BL thick). Each fish "
        "heeds its 7 nearest neighbours (topological rule, Ballerini et al. 2008).",
        **BURST, accelerate={"force": 0.0004, "mass": 0.0005, "a_theta": 8.0, "a_phi": 30.0},
        actuator={"max_speed": 0.15, "max_angular_speed": 8.0, "ramp_time": RAMP},
        collision=body(0.18),
        habitat={"depth_centre": 0.5, "depth_width": 0.5, "depth_weight": 0.5,
                 "wall_brake": 0.8},
        fin={"body_length": 0.03, "stride": 0.6},
        senses={"view_range": 0.08, "eat_distance": 0.008},
        schooling={"separation": 1.0, "alignment": 1.0, "attraction": 0.8,
                   "neighbour_range": 0.25, "min_distance": 0.6,
                   "topological_k": TOPOLOGICAL},
        body={**BODY, "spine_amplitude": 10.0, "pectoral_amplitude": 25.0,
              "pectoral_frequency": 5.0},
        individual={"variety": 0.1}),
    "angelfish": mk(
        "Angelfish", "Pterophyllum scalare, body about 10 cm long (FishBase: 7.5 cm "
        "standard length, deep body and long fins). Slow and stately: cruises near "
        f"1 BL/s, steers with its pectoral fins, loose groups. {VIDELER} for median and "
        "paired-fin swimmers. Keeps to the middle and upper water among plants and roots "
        "(aquarium literature), so a depth band over the upper middle; a tall, thin disc "
        "(capsule 0.3 BL thick). Heeds its 7 nearest neighbours (Ballerini et al. 2008).",
        **CALM, accelerate={"force": 0.01, "mass": 0.03, "a_theta": 6.0, "a_phi": 25.0,
                            "body_radius": 0.12},
        glide={"area_v": 0.2},
        actuator={"max_speed": 0.2, "max_angular_speed": 3.0, "ramp_time": 0.125},
        collision=body(0.3),
        habitat={"depth_centre": 0.65, "depth_width": 0.5, "depth_weight": 0.5},
        fin={"body_length": 0.10, "stride": 0.5, "fin_max_angle": 15.0},
        senses={"view_range": 0.2, "eat_distance": 0.02},
        schooling={"separation": 0.6, "alignment": 0.2, "attraction": 0.2,
                   "neighbour_range": 0.3, "min_distance": 0.8,
                   "topological_k": TOPOLOGICAL},
        body={**BODY, "spine_amplitude": 6.0, "pectoral_amplitude": 35.0,
              "pectoral_frequency": 2.0},
        individual={"variety": 0.1}),
    "goldfish": mk(
        "Goldfish", "Carassius auratus, about 12 cm (a common aquarium size; FishBase "
        "gives up to 48 cm for wild fish). Cruises 1-2 BL/s with gentle bursts; loose "
        f"shoaling. {VIDELER} for cyprinids. Forages on the bottom, sifting the "
        "substrate (a cyprinid bottom feeder), so it is drawn to the sand and keeps low; "
        "stout (capsule 0.3 BL thick). Heeds its 7 nearest neighbours (Ballerini et al. "
        "2008).",
        selection=BURST["selection"], brake={"b_v": 6.0, "b_w": 3.0},
        accelerate={"force": 0.02, "mass": 0.04, "a_theta": 8.0, "a_phi": 30.0,
                    "body_radius": 0.12},
        actuator={"max_speed": 0.24, "max_angular_speed": 4.0, "ramp_time": 0.15},
        collision=body(0.3),
        habitat={"depth_centre": 0.3, "depth_width": 0.5, "depth_weight": 0.5,
                 "bottom_affinity": 0.4, "wall_distance": 0.75, "wall_weight": 0.3,
                 "wall_brake": 0.3},
        fin={"body_length": 0.12, "stride": 0.6, "fin_max_angle": 30.0},
        senses={"view_range": 0.18, "eat_distance": 0.025},
        schooling={"separation": 0.5, "alignment": 0.2, "attraction": 0.3,
                   "neighbour_range": 0.35, "min_distance": 0.6,
                   "topological_k": TOPOLOGICAL},
        body={**BODY, "spine_amplitude": 14.0, "pectoral_amplitude": 30.0,
              "pectoral_frequency": 2.5},
        individual={"variety": 0.15}),
}

if __name__ == "__main__":
    for key, params in PRESETS.items():
        print(save_preset(params, ROOT / "presets" / f"{key}.json"))
