"""The virtual fish school: the paper's five layers, vectorised over N fish.

One step, in the paper's order (each layer in a module of its own):

1. vision (``senses.py``): walls, obstacles, food, predator, neighbours, goal;
2. sensory memory and mode (``memory.py``): free or target-oriented swimming;
3. selection (``selection.py``): stage 1 the Markov chain, stage 2 the module's draws;
4. actuator (``actuator.py``): force (eqs. 3-11), drag (eqs. 12-16), physical limits;
5. body (``body.py``): turning, the fin (eqs. 17-18) and the move;

then the hard constraints (``constraints.py``) and sampling at the output frame rate
(``sampling.py``). The school's state (``state.py``) is made once and passed to each.
The senses look every ``sense_interval``; everything else runs every step.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from . import rng
from .actuator import Actuator
from .body import Body, body_quaternion
from .constraints import Constraints
from .fright import Fright
from .jitter import Jitter
from .memory import Memory
from .params import FishParams, ParamError
from .sampling import Sampler, result
from .selection import Selection
from .senses import Senses
from .state import ACCELERATE, BRAKE, CRUISE, FREE, GLIDE, TARGET, School, new_school
from .traits import per_fish
from .world import Food, Points, SdfGrid, SimCancelled, SimConfig, SimResult, Tank

__all__ = ["ACCELERATE", "BRAKE", "CRUISE", "FREE", "GLIDE", "TARGET", "Food", "Points",
           "SdfGrid", "SimCancelled", "SimConfig", "SimResult", "Tank",
           "body_quaternion", "simulate"]


def _checked(fish: list[FishParams], config: SimConfig, fish_seeds):
    """Seeds, keys and per-fish parameters of a valid school, or a ParamError."""
    if not fish:
        raise ParamError("nothing to simulate: the school has no fish")
    if not all(isinstance(f, FishParams) for f in fish):
        raise ParamError("fish: every entry must be a FishParams")
    n, dt = len(fish), float(config.dt)
    seeds = np.arange(n) if fish_seeds is None else np.asarray(fish_seeds, dtype=np.int64)
    if seeds.shape != (n,):
        raise ParamError(f"fish_seeds: need one seed per fish ({n}), got {seeds.shape}")
    keys = rng.fish_keys(config.seed, seeds)
    P = per_fish(fish, keys)
    for i, f in enumerate(fish):
        if f.selection.decision_interval < dt - 1e-12:
            raise ParamError(f"fish {i} ({f.name}): selection.decision_interval = "
                             f"{f.selection.decision_interval:g} s is shorter than the "
                             f"simulation step {dt:g} s; raise it or lower the step")
    size = config.tank.size
    if np.any(P.fin.body_length >= size.min()):
        i = int(np.argmax(P.fin.body_length >= size.min()))
        raise ParamError(f"fish {i} ({fish[i].name}) is {P.fin.body_length[i]:.3g} m long, "
                         f"larger than the tank's smallest edge {size.min():.3g} m: "
                         "make the tank bigger or the fish smaller")
    return seeds, keys, P


def _sense(senses: Senses, memory: Memory, fright: Fright, s: School, step: int, t: float,
           food_here: bool) -> None:
    """Layers 1-2 at a sensing instant (walls and obstacles come first, in ``simulate``):
    food, predator or a spontaneous fright (S1) and the free-swimming drift, then the
    mode into the state."""
    if food_here and s.alive.any():
        sees, nearest = senses.food_seen(s)
        memory.food(s, t, sees, nearest, senses.fpos, senses.head)
    if senses.startle_on or fright.on:
        memory.fear(s, step, t, *_frightened(senses, fright, s, step, t))
    senses.look_around(s, step)
    if senses.drifting:
        s.bias = senses.drift(s, t, step)
    memory.settle(s)


def _frightened(senses: Senses, fright: Fright, s: School, step: int, t: float
                ) -> tuple[np.ndarray, np.ndarray]:
    """The fish a predator startles, or that startle on their own (S1), and the way
    each flees (3, n): off the predator where it is near."""
    near, away = senses.predator_near(s, t) if senses.startle_on else (None, None)
    if not fright.on:
        return near, away
    hit, way = fright.startled(step, s.local)
    if near is None:
        return hit, way
    return near | hit, np.where(near, away, way)


def _look(senses: Senses, memory: Memory, s: School, t: float) -> None:
    """Layers 1-2: walls and obstacles in view are remembered; the mode follows."""
    memory.look_at(t)
    any_wall, steer = senses.walls(s)
    if steer is not None:
        memory.wall(s, any_wall, steer)
    if senses.obstacles is not None:
        seen = senses.obstacles_seen(s, any_wall)
        if seen is not None:
            memory.wall(s, *seen)
    memory.wall_mode(s)


def simulate(fish: list[FishParams], config: SimConfig, *, fish_seeds=None,
             initial_position=None, initial_yaw=None, initial_pitch=None,
             progress: Callable[[float], bool] | None = None) -> SimResult:
    """Run the school for ``config.n_frames`` samples at ``config.fps``."""
    seeds, keys, P = _checked(fish, config, fish_seeds)
    n, dt = len(fish), float(config.dt)
    margin = np.minimum(P.fin.body_length / 2.0, 0.45 * (config.tank.size / 2.0).min())
    senses = Senses(P, config, n)
    s = new_school(keys, P, config.tank, margin, senses.m_food, initial_position,
                   initial_yaw, initial_pitch)
    sampler = Sampler(config, n)
    total_steps = sampler.total_steps
    sense_steps = max(1, round(config.sense_interval / dt))
    memory = Memory(P, dt, sense_steps, n)
    selection = Selection(P, keys, dt, total_steps)
    fright = Fright(P, keys, sense_steps * dt, config.tank)  # S1: off unless one startles
    actuator = Actuator(P, dt, n, senses.startle_on or fright.on, config.tank)
    body = Body(P, dt, s)
    jitter = Jitter(P, keys, dt)  # J1: off unless a fish has turn jitter
    constraints = Constraints(P, config, margin, senses.schooling, n)
    report_every = max(1, total_steps // 100)

    body.attitude(s)
    constraints.to_local(s)
    constraints.place(s)
    # The layers' step methods, looked up once (the loop runs them ~10^4-10^5 times).
    touch, thrust, drag, limit = senses.food_contact, actuator.thrust, actuator.drag, \
        actuator.limit
    hold, move, constrain, take = sampler.hold, body.move, constraints.apply, sampler.take
    for step in range(total_steps):
        t = step * dt
        hold(s)  # the sampled rows at the step's start
        sense = step % sense_steps == 0
        if sense:
            _look(senses, memory, s, t)
        food_here = touch(s, t)  # eating is contact: every step
        if food_here and not sense:
            memory.chase(s, senses.fpos, senses.head)
        if sense:
            _sense(senses, memory, fright, s, step, t, food_here)
        if step >= s.next_due:
            selection.decide(s, step)
            actuator.set_module(s)
        thrust(s)  # layer 4: force (eqs. 3-11), drag (eqs. 12-16), limits
        drag(s)
        limit(s)
        if jitter.on:
            jitter.step(s, step)
        if actuator.rest_on:  # B1: slow fish out of a bout rest
            actuator.rest(s)
        move(s)  # layer 5: turn, fin (eqs. 17-18) and move
        constrain(s)
        take(s, step)
        if progress is not None and step % report_every == 0:
            if progress(step / total_steps) is False:
                raise SimCancelled("simulation cancelled")
    return result(fish, config, P, seeds, s, sampler)
