"""Sampling the state at the output frame rate, and the result built from the samples."""

from __future__ import annotations

import json

import numpy as np
from numpy import copyto, hypot, sin, subtract

from .body import body_pose, body_quaternion
from .params import FishParams
from .ripple import surge
from .state import LERP, MODE_ROW, MODULE_ROW, ROWS, School
from .traits import Traits, unique
from .world import SimConfig, SimResult


def sample_plan(fps: float, n_frames: int, rate: float):
    """Internal step index and fraction for each output sample (exact for shared times)."""
    t = np.arange(n_frames, dtype=np.float64) / fps
    s = t * rate
    step = np.floor(s + 1e-9).astype(np.int64)
    frac = np.clip(s - step, 0.0, 1.0)
    return t, step, frac


class Sampler:
    """The output instants that fall in each step, interpolated or held (state rows)."""

    def __init__(self, config: SimConfig, n: int) -> None:
        self.times, s_step, self.frac = sample_plan(float(config.fps), int(config.n_frames),
                                                    1.0 / float(config.dt))
        self.OUT = np.empty((len(self.times), ROWS, n))
        self.total_steps = int(s_step[-1]) + 1
        self.bounds = np.searchsorted(s_step, np.arange(self.total_steps + 1),
                                      side="left").tolist()
        self.prev = np.empty((LERP, n))  # the interpolated rows at the start of the move

    def hold(self, s: School) -> None:
        """Keep the interpolated rows as they are at the start of this step (before the
        senses, the actuator and the move change them)."""
        copyto(self.prev, s.lerp_rows)

    def take(self, s: School, step: int) -> None:
        """Sample the instants in [t, t + dt]: pose, speed, turn rates and fear linear
        between the step's start and end, module and mode held."""
        j0, j1 = self.bounds[step], self.bounds[step + 1]
        if j1 <= j0:
            return
        prev = self.prev
        if j1 == j0 + 1:
            o = self.OUT[j0]
            o_lerp = o[:LERP]
            subtract(s.lerp_rows, prev, out=o_lerp)
            o_lerp *= self.frac[j0]
            o_lerp += prev
            o[LERP:] = s.held_rows
        else:
            fr = self.frac[j0:j1][:, None, None]
            self.OUT[j0:j1, :LERP] = prev + (s.lerp_rows - prev) * fr
            self.OUT[j0:j1, LERP:] = s.held_rows


def result(fish: list[FishParams], config: SimConfig, P: Traits, seeds: np.ndarray,
           s: School, sampler: Sampler) -> SimResult:
    """The samples as a SimResult: the fin angle fin_max sin(phase) (eq. 18), and the
    body's pose (spine, head, pectorals, roll)."""
    OUT = sampler.OUT
    out_pos = np.ascontiguousarray(OUT[:, 3:6].transpose(0, 2, 1))
    out_yaw, out_pitch, out_phase, out_speed, out_wyaw, out_fear = (
        np.ascontiguousarray(OUT[:, r]) for r in (0, 1, 2, 6, 7, 9))
    out_w = hypot(OUT[:, 8], out_wyaw)
    out_module = OUT[:, MODULE_ROW].astype(np.int8)
    out_mode = OUT[:, MODE_ROW].astype(np.int8)
    sampler.OUT = None
    ripple = P.fin.surge_ripple
    if np.any(ripple > 0):  # U1: the speed's ripple at twice the beat, when sampled
        out_pos, out_speed = surge(out_pos, out_speed, out_phase, out_yaw, out_pitch,
                                   ripple, P.fin.stride * P.fin.body_length)

    pose = body_pose(out_phase, out_wyaw, out_speed, out_module, float(config.fps), P)
    quat = body_quaternion(out_yaw, out_pitch, pose["roll"])
    fin_max = P.fin.fin_max_angle
    sets, which = unique(fish)
    params = json.dumps({"presets": [f.to_dict() for f in sets],
                         "fish_preset": which.tolist(),
                         "config": {"fps": config.fps, "n_frames": config.n_frames,
                                    "seed": config.seed, "dt": float(config.dt),
                                    "sense_interval": config.sense_interval,
                                    "fish_seeds": seeds.tolist()}})
    tank = config.tank
    return SimResult(
        time=sampler.times, position=out_pos, quaternion=quat, speed=out_speed,
        module=out_module, mode=out_mode,
        fin_angle=fin_max[None, :] * sin(out_phase), fin_phase=out_phase,
        yaw=out_yaw, pitch=out_pitch, angular_speed=out_w, body_length=P.fin.body_length,
        contained_count=s.contained, transition_counts=s.counts,
        food_eaten_time=s.eaten_time, food_eaten_by=s.eaten_by,
        tank_matrix=tank.matrix.copy(), tank_size=tank.size.copy(),
        fps=float(config.fps), params=params,
        extra={"yaw_rate": out_wyaw, "fear": out_fear, "separated_count": s.separated,
               "collided_count": s.collided,
               **({"tank_shape": np.array(tank.shape)} if tank.round else {}),
               **pose})
