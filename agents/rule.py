"""Transparent rule-based baselines: ``rule`` (an overtaker) and ``idle`` (a follower).

Both output the physical input ``[a, delta]``, clipped to ``ev_u_min/ev_u_max`` and to the rate
bound ``ev_du_max`` relative to their previous output (zero at the start of an episode, as in
the env and the MPC). They read the measured observation only (no prediction, no filter).

Longitudinal: IDM (Treiber et al. 2000)
---------------------------------------
``a = a_max * (1 - (v / v0)^4 - (s* / g)^2)`` with ``s* = s0 + v T + v (v - vx) / (2 sqrt(a_max b))``,
desired speed ``v0 = ev_v_ref``, net gap ``g = x - s - veh_length``, time gap ``T``
(``time_gap``), minimum gap ``s0`` (``min_gap``), acceleration ``a_max`` (``max_accel``),
comfortable deceleration ``b`` (``comfort_decel``). The interaction term ``(s*/g)^2`` is used
only while the EV is behind the TV (``s < x``) and *in conflict* with it laterally:
``|y - d| < veh_width + overlap_margin`` now or at any time until the EV would be fully past
(``(veh_length - (s - x)) / (v - vx)``, at most ``lateral_lookahead``), extrapolating both
lateral speeds (``vy`` and ``v sin(phi)``) as constant: a blocker moving into the EV's path
counts before it gets there. Otherwise only the free-road term ``1 - (v/v0)^4``. In conflict
with a non-positive net gap (alongside, nose behind the TV's centre): the hardest braking.
In conflict with the nose ahead of the TV's centre but not yet past (``0 <= s - x < veh_length``,
a blocker squeezing the EV): ``a_max`` to complete the pass. (``idle`` sets
``follow_any_lane=True``: it follows the TV wherever it is, so it never passes.)

Lateral: a PD controller on ``(d_target - d)`` and the heading ``phi``
----------------------------------------------------------------------
With the slip angle ``alpha = atan(l_r / (l_f + l_r) tan(delta))`` held over one period ``T``,
the kinematic bicycle at speed ``v`` is, for small angles, the discrete double integrator
``phi+ = phi + (v T / l_r) alpha``, ``d+ = d + v T phi + (v T + v^2 T^2 / (2 l_r)) alpha``.
At 60 m/s the car is very agile (``delta = 0.2`` turns it by 0.6 rad in one step), so fixed
gains would be either sluggish at low speed or unstable at high speed. The PD law

    alpha = k_phi(v) * (phi_cmd - phi),   phi_cmd = clip(k_d(v) / k_phi(v) * (d_target - d), ±phi_max)

uses gains scheduled with ``v`` that place both closed-loop poles of that discrete model at
``pole`` (per step; real and equal: critically damped, no overshoot). With
``c = v^2 T^2 / (2 l_r)``: ``k_d = (1 - pole)^2 / (2 c)``,
``k_phi = (1 - pole^2 - (v T - c) k_d) / (v T / l_r)``. The heading command is clipped to
``±phi_max`` so a large lateral error gives a bounded lateral speed ``v sin(phi_max)``; then
``delta = atan((l_f + l_r) / l_r * tan(alpha))``.

Overtaking rules (``rule``)
---------------------------
1. *Side*: the free road beside the TV is ``left = d_max - (y + w)`` and
   ``right = (y - w) + d_max`` (``w = veh_width``). The first choice is the larger (ties: left).
   Later the side switches only if the other side's room exceeds the current one by
   ``switch_hysteresis`` metres, and never while the side is locked: once the gap ``x - s`` is
   below ``lock_gap`` (alongside or about to be, a switch would cut across the TV).
2. *Target*: beside the TV on that side, ``y ± (veh_width + clearance)``, clipped to
   ``±(d_max - edge_margin)``. If the road is too narrow there, the EV cannot get clear of the
   TV's lane band and the IDM term makes it follow until the room opens up.
3. *Done*: once past the TV (``s - x > veh_length``) or with the TV behind, the target is
   ``ev_d_ref``.

``idle`` holds ``ev_d_ref`` and follows the TV with IDM (never overtakes; a lower bound).

Several opponents (``config["opponents"]``): the speed obeys the most restrictive TV (blocked by
any, else following the one with the largest IDM ratio, else squeezed by any); the side and
target rules apply to the *TV in focus*, the nearest one not yet passed, its side chosen afresh
once the previous one is passed. With one TV this is exactly the agent above.

On a circuit (``spec.track``; helpers in :mod:`agents.rule_circuit`)
--------------------------------------------------------------------
The same loops on the Frenet state, with the road the team knows (:func:`agents.road.agent_road`);
on the straight road none of this runs (bit for bit the controllers above).

* *Speed*: the cap is the least grip speed ``road.speed_limit`` over the next ``speed_preview``
  seconds (scaled by ``sqrt(1 - κ d)`` on the inside of a corner). The free-road law is
  ``a = min(ev_u_max[0], speed_gain (min(ev_v_ref, cap) - v))``: it brakes down to the cap and
  drives out of a corner as hard as the car can (IDM's ``max_accel (1 - (v/v0)^4)`` would lose
  seconds at every exit); ``speed_preview = 1 / speed_gain`` cancels the lag of that first-order
  tracker on the profile's braking ramps. Following (as above), ``a = min(a_free, max(a_free,
  max_accel) (1 - (s*/g)^2))``: the IDM interaction, its gain raised while the free law
  accelerates harder; blocked, the hardest braking.
* *Steering*: the PD acts on top of the curvature feed-forward ``sin alpha_ff = l_r κ / (1 - κ d)``
  (``κ`` half a period ahead), which holds the parallel at ``phi = -alpha_ff``; so
  ``alpha = alpha_ff + k_phi (phi_cmd - alpha_ff - phi)``, and ``|delta| <= road.grip_steering(v)``.
* *Sides and targets*: the free road beside the TV is read at its position,
  ``left = d_hi(x) - (y + w)``, ``right = (y - w) - d_lo(x)``; targets stay within
  ``[d_lo + edge_margin, d_hi - edge_margin]`` of the narrowest limits at ``s``, ``x``,
  ``x + veh_length`` and over the road the EV covers in the next ``edge_preview`` seconds (the
  road narrows on its way; until 0.12.6 a target beside a TV far ahead held a lap's worth of
  narrowings it could not take: a flying lap left the road on 13 of the 25 circuits). The side is
  also locked once the EV would close the gap to ``lock_gap`` within ``lock_time`` (the free road changes along a circuit; a late switch cuts across the TV).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from agents.base import Agent, Diagnostics
from agents.road import AgentRoad, agent_road
from agents.rule_circuit import curvature_alpha, local_limits, speed_cap
from agents.validation import check_bool, check_int, check_real


@dataclass(frozen=True)
class IDMOptions:
    """Longitudinal (IDM) and lateral (PD) parameters shared by both baselines."""

    time_gap: float = 0.8
    """IDM desired time gap ``T`` [s]."""
    min_gap: float = 2.0
    """IDM minimum net gap ``s0`` [m]."""
    max_accel: float = 3.0
    """IDM acceleration ``a_max`` [m/s^2]."""
    comfort_decel: float = 4.0
    """IDM comfortable deceleration ``b`` [m/s^2]."""
    overlap_margin: float = 0.5
    """Lateral conflict: ``|y - d| < veh_width + overlap_margin`` (now or extrapolated) [m]."""
    lateral_lookahead: float = 1.5
    """Extrapolate the lateral offset at most this far [s] when testing for a conflict."""
    pole: float = 0.6
    """Closed-loop pole of the lateral loop per step (0 < pole < 1; larger = slower)."""
    phi_max: float = 0.1
    """Largest commanded heading [rad] (bounds the lateral speed to ``v sin(phi_max)``)."""
    edge_margin: float = 0.3
    """Lateral targets stay within ``±(d_max - edge_margin)`` [m]."""
    min_gain_speed: float = 5.0
    """The lateral gains are scheduled with ``max(v, min_gain_speed)`` [m/s]."""
    speed_preview: float = 0.5
    """Circuit: the speed cap is the least grip speed over the next ``speed_preview`` s [s]."""
    speed_samples: int = 5
    """Circuit: points of the speed profile read over that preview."""
    speed_gain: float = 2.0
    """Circuit: ``a <= speed_gain * (cap - v)`` (brakes down to the cap) [1/s]."""
    inside_scale: float = 0.5
    """Circuit: on the inside of a corner the cap scales by ``sqrt(1 - κ d)``, at least by this."""
    edge_preview: float = 2.0
    """Circuit: lateral targets also keep within the road over the next ``edge_preview`` s [s]
    (at ``speed_samples`` points)."""

    def __post_init__(self) -> None:
        for name in ("time_gap", "min_gap", "overlap_margin", "lateral_lookahead", "edge_margin"):
            check_real(name, getattr(self, name), low=0.0)
        for name in ("max_accel", "comfort_decel", "phi_max", "min_gain_speed", "speed_gain"):
            check_real(name, getattr(self, name), low=0.0, low_open=True)
        check_real("pole", self.pole, low=0.0, high=1.0, low_open=True, high_open=True)
        check_real("speed_preview", self.speed_preview, low=0.0)
        check_real("edge_preview", self.edge_preview, low=0.0)
        check_int("speed_samples", self.speed_samples, low=1)
        check_real("inside_scale", self.inside_scale, low=0.0, high=1.0, low_open=True)


@dataclass(frozen=True)
class RuleOptions(IDMOptions):
    clearance: float = 1.5
    """Lateral target beside the TV: ``y ± (veh_width + clearance)`` [m]."""
    switch_hysteresis: float = 1.0
    """Switch sides only if the other side has this much more free road [m]."""
    lock_gap: float = 10.0
    """No side switch once the gap ``x - s`` is below this [m]."""
    lock_time: float = 1.5
    """Circuit: ...nor once the EV closes that gap to ``lock_gap`` within this time [s]."""

    def __post_init__(self) -> None:
        super().__post_init__()
        for name in ("clearance", "switch_hysteresis", "lock_gap", "lock_time"):
            check_real(name, getattr(self, name), low=0.0)


@dataclass(frozen=True)
class IdleOptions(IDMOptions):
    follow_any_lane: bool = True
    """Follow the TV wherever it is laterally (True: never pass); False: only in its lane band."""

    def __post_init__(self) -> None:
        super().__post_init__()
        check_bool("follow_any_lane", self.follow_any_lane)


@dataclass(kw_only=True)
class RuleDiagnostics(Diagnostics):
    """What one step of a rule-based agent did."""

    d_target: float
    side: str | None
    following: bool
    """The IDM interaction term was active (TV ahead and in lateral conflict, or ``follow_any_lane``)."""
    idm_accel: float


class _IDMLaneAgent(Agent):
    """IDM longitudinally, pole-placement PD laterally; subclasses choose the lateral target."""

    Options = IDMOptions
    follow_any_lane = False
    max_opponents = 4

    def __init__(self, env: gym.Env, **options: Any) -> None:
        super().__init__(env, **options)
        self._u_prev = np.zeros(2)
        self._step = 0
        self._road: AgentRoad | None = agent_road(self.spec) if self.spec.on_circuit else None

    def reset(self, seed: int | None = None) -> None:
        super().reset(seed)
        self._u_prev = np.zeros(2)
        self._step = 0
        self._road = agent_road(self.spec) if self.spec.on_circuit else None

    # --- the two loops ---------------------------------------------------------------------
    def _longitudinal(self, obs: np.ndarray, follow_any_lane: bool) -> tuple[float, bool]:
        """IDM on the straight road; on a circuit the grip-speed law with the IDM interaction."""
        cfg, opt = self.spec, self.options
        mode, ratio = self._interaction(obs, follow_any_lane)
        if self._road is None:
            free = 1.0 - (max(float(obs[3]), 0.0) / max(cfg.ev_v_ref, 1e-3)) ** 4
            if mode == "squeezed":
                return opt.max_accel, False  # alongside and squeezed: complete the pass
            if mode == "free":
                return opt.max_accel * free, False
            if mode == "blocked":
                return cfg.ev_u_min[0], True
            return opt.max_accel * (free - ratio), True
        s, d, _, v = (float(z) for z in obs[:4])
        cap = speed_cap(self._road, s, v, d, opt.speed_preview, opt.speed_samples, opt.inside_scale)
        track = min(cfg.ev_u_max[0], opt.speed_gain * (min(cfg.ev_v_ref, cap) - v))
        if mode == "blocked":
            return cfg.ev_u_min[0], True
        if mode == "following":
            return min(track, max(track, opt.max_accel) * (1.0 - ratio)), True
        return track, False

    def _interaction(self, obs: np.ndarray, follow_any_lane: bool) -> tuple[str, float]:
        """How the TVs bear on the speed: the most restrictive of each TV's (:meth:`_interaction_with`):
        ``"blocked"`` by any, else ``"following"`` the one with the largest ratio, else ``"squeezed"``
        by any, else ``"free"``."""
        modes = [
            self._interaction_with(obs[:4], obs[4 + 4 * i : 8 + 4 * i], follow_any_lane)
            for i in range(len(obs) // 4 - 1)
        ]
        for mode in ("blocked", "following", "squeezed"):
            ratios = [ratio for m, ratio in modes if m == mode]
            if ratios:
                return mode, max(ratios)
        return "free", 0.0

    def _interaction_with(self, ev: np.ndarray, tv: np.ndarray, follow_any_lane: bool) -> tuple[str, float]:
        """How one TV bears on the speed: ``"free"``, ``"squeezed"`` (complete the pass),
        ``"blocked"`` (in conflict with a non-positive net gap) or ``"following"`` with the IDM
        interaction ratio ``(s* / g)^2`` (module doc; 0.0 unless following)."""
        cfg, opt = self.spec, self.options
        s, d, phi, v = (float(z) for z in ev)
        x, vx, y, vy = (float(z) for z in tv)
        gap = x - s - cfg.veh_length
        rel = s - x
        # Lateral offset TV - EV now and extrapolated (constant lateral speeds) until the EV is
        # fully past (s - x = veh_length), at most lateral_lookahead ahead: the least |offset|.
        offset, rate = y - d, vy - v * math.sin(phi)
        horizon = min(max(cfg.veh_length - rel, 0.0) / max(v - vx, 1e-3), opt.lateral_lookahead)
        # rate * rate, not rate: below ~1e-154 m/s the square underflows to 0 (a ZeroDivisionError)
        rate2 = rate * rate
        t_min = min(max(-offset * rate / rate2, 0.0), horizon) if rate2 > 0.0 else 0.0
        overlap = abs(offset + rate * t_min) < cfg.veh_width + opt.overlap_margin
        if overlap and 0.0 <= rel < cfg.veh_length and not follow_any_lane:
            return "squeezed", 0.0
        if not (rel < 0.0 and (overlap or follow_any_lane)):
            return "free", 0.0
        if gap <= 0.0:
            return "blocked", 0.0
        s_star = (
            opt.min_gap
            + v * opt.time_gap
            + v * (v - vx) / (2.0 * math.sqrt(opt.max_accel * opt.comfort_decel))
        )
        s_star = max(s_star, 0.0)
        return "following", (s_star / gap) ** 2

    def _steer(self, obs: np.ndarray, d_target: float) -> float:
        cfg, opt = self.spec, self.options
        s, d, phi, v_now = (float(z) for z in obs[:4])
        v = max(v_now, opt.min_gain_speed)
        dt, l_r, l_f = cfg.dt, cfg.l_r, cfg.l_f
        gain_phi_alpha = v * dt / l_r  # phi+ = phi + (v T / l_r) alpha
        c = v * v * dt * dt / (2.0 * l_r)
        p = opt.pole
        k_d = (1.0 - p) ** 2 / (2.0 * c)
        k_phi = (1.0 - p * p - (v * dt - c) * k_d) / gain_phi_alpha
        phi_cmd = float(np.clip(k_d / k_phi * (d_target - d), -opt.phi_max, opt.phi_max))
        if self._road is None:
            alpha = float(np.clip(k_phi * (phi_cmd - phi), -1.0, 1.0))
        else:  # hold the parallel through the corner: alpha_ff at phi = -alpha_ff (rule_circuit)
            alpha_ff = curvature_alpha(self._road, s, d, v_now, dt, l_r)
            alpha = float(np.clip(alpha_ff + k_phi * (phi_cmd - alpha_ff - phi), -1.0, 1.0))
        return math.atan((l_f + l_r) / l_r * math.tan(alpha))

    def _target(self, obs: np.ndarray) -> tuple[float, str | None]:
        return self.spec.ev_d_ref, None

    def act(self, obs: np.ndarray, info: Mapping[str, Any] | None = None) -> np.ndarray:
        obs = self.checked_observation(obs)
        cfg = self.spec
        d_target, side = self._target(obs)
        accel, following = self._longitudinal(obs, self.follow_any_lane)
        delta = self._steer(obs, d_target)
        u = np.array([accel, delta])
        du = np.asarray(cfg.ev_du_max)
        u = np.clip(u, self._u_prev - du, self._u_prev + du)
        u = np.clip(u, cfg.ev_u_min, cfg.ev_u_max)
        if self._road is not None:  # the grip the env lets through (it would clip it anyway)
            grip = self._road.grip_steering(float(obs[3]))
            u[1] = min(max(u[1], -grip), grip)
        self._u_prev = u
        self._step += 1
        self.diagnostics = RuleDiagnostics(
            step=self._step, action=u.copy(), d_target=d_target, side=side, following=following,
            idm_accel=accel,
        )  # fmt: skip
        return u.copy()


class IdleAgent(_IDMLaneAgent):
    """Lane keeping at ``ev_d_ref`` and the reference speed, IDM-following the TV: never overtakes."""

    name = "idle"
    Options = IdleOptions

    @property
    def follow_any_lane(self) -> bool:  # type: ignore[override]
        return self.options.follow_any_lane


class RuleAgent(_IDMLaneAgent):
    """Rule-based overtaker: pick the roomier side beside the TV, go there, pass, return (module doc)."""

    name = "rule"
    Options = RuleOptions

    def reset(self, seed: int | None = None) -> None:
        super().reset(seed)
        self._side: str | None = None
        self._focus: int | None = None
        self.counters = {"side_switches": 0}

    def _target(self, obs: np.ndarray) -> tuple[float, str | None]:
        cfg, opt = self.spec, self.options
        s = float(obs[0])
        # Several TVs: go for the nearest one not yet passed (its side chosen afresh once the
        # previous one is passed); all passed, or one TV passed, back to the reference line.
        ahead = [i for i in range(len(obs) // 4 - 1) if s - float(obs[4 + 4 * i]) <= cfg.veh_length]
        if not ahead:
            return cfg.ev_d_ref, self._side
        focus = min(ahead, key=lambda i: float(obs[4 + 4 * i]))
        if focus != self._focus:  # a new TV to pass: its side is chosen afresh
            self._focus, self._side = focus, None
        x, _, y, _ = (float(z) for z in obs[4 + 4 * focus : 8 + 4 * focus])
        w, d_max = cfg.veh_width, cfg.d_max
        if self._road is None:
            room = {"left": d_max - (y + w), "right": (y - w) + d_max}
            lo, hi = -(d_max - opt.edge_margin), d_max - opt.edge_margin
        else:  # the local limits beside the TV, and the narrowest between here and there
            d_lo, d_hi = self._road.limits(x)
            room = {"left": d_hi - (y + w), "right": (y - w) - d_lo}
            reach = max(float(obs[3]), 0.0) * opt.edge_preview
            on_the_way = tuple(s + reach * i / opt.speed_samples for i in range(1, opt.speed_samples + 1))
            d_lo, d_hi = local_limits(self._road, (s, x, max(s, x) + cfg.veh_length, *on_the_way))
            lo, hi = d_lo + opt.edge_margin, d_hi - opt.edge_margin
        if self._side is None:
            self._side = "left" if room["left"] >= room["right"] else "right"
        elif x - s >= opt.lock_gap + self._lock_extra(obs):
            other = "right" if self._side == "left" else "left"
            if room[other] > room[self._side] + opt.switch_hysteresis:
                self._side = other
                self.counters["side_switches"] += 1
        sign = 1.0 if self._side == "left" else -1.0
        return float(np.clip(y + sign * (w + opt.clearance), lo, hi)), self._side

    def _lock_extra(self, obs: np.ndarray) -> float:
        """Circuit: the distance the EV closes on the TV in focus in ``lock_time`` (0 on the straight road)."""
        if self._road is None:
            return 0.0
        vx = float(obs[5 + 4 * (self._focus or 0)])
        return self.options.lock_time * max(float(obs[3]) - vx, 0.0)

    def act(self, obs: np.ndarray, info: Mapping[str, Any] | None = None) -> np.ndarray:
        u = super().act(obs, info)
        assert self.diagnostics is not None  # set by every act
        self.diagnostics.counters = dict(self.counters)
        return u
