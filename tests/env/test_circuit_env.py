"""``Overtake-v0`` on circuits (issue 11, SPEC §9): the env's behaviour on a curved track.

What is checked here is what a controller or a benchmark relies on: the API and determinism
on a circuit, the straight road untouched, track selection and its errors, off-road against
the local widths per side, collisions between the real (world) bodies, the grip limit on the
steering, the start on the lap, lap timing, the curvature preview, the TV's speed and lateral
limits on the lap, the circuit blocker, and vectorised envs.
"""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import gp_overtake_env  # noqa: F401  (registers Overtake-v0)
from gp_overtake_env import tracks
from gp_overtake_env.circuit import NEAR
from gp_overtake_env.dynamics import ev_advance, tv_advance, wrap_angle
from gp_overtake_env.errors import ConfigError
from gp_overtake_env.geometry import rectangles_overlap, swept_rectangles_overlap, tv_pose

WIDE_STEERING = {"ev_u_min": (-15.0, -0.6), "ev_u_max": (10.0, 0.6)}
"""Steering that takes the tightest shipped corners (``atan(4 / 7) = 0.52``), as the circuit preset."""


# --- helpers ---------------------------------------------------------------------------------------
def _make(scenario="paper", max_episode_steps=None, **config):
    kwargs = {} if max_episode_steps is None else {"max_episode_steps": max_episode_steps}
    return gym.make("Overtake-v0", scenario=scenario, config=config, **kwargs)


def _rollout(env, seed, actions):
    """Everything observable over ``actions`` (auto-reset on episode end), as arrays."""
    obs, info = env.reset(seed=seed)
    rows = [np.concatenate([obs, info["ev_state"], info["tv_state"]])]
    rewards, flags = [], []
    for action in actions:
        obs, reward, terminated, truncated, info = env.step(action)
        rows.append(np.concatenate([obs, info["ev_state"], info["tv_state"], info["action_applied"]]))
        rewards.append(reward)
        flags.append((terminated, truncated, info["collision"], info["off_road"], info["overtaken"]))
        if terminated or truncated:
            obs, info = env.reset()
            rows.append(np.concatenate([obs, info["ev_state"], info["tv_state"]]))
    return np.concatenate(rows), np.array(rewards), flags


def _random_actions(env, n, seed):
    rng = np.random.default_rng(seed)
    return [rng.uniform(env.action_space.low, env.action_space.high) for _ in range(n)]


def _sharpest(track):
    """Arc length and curvature of the sharpest node of a track."""
    s = track.s_grid
    kappa = np.asarray(track.curvature(s))
    i = int(np.argmax(np.abs(kappa)))
    return float(s[i]), float(kappa[i])


def _frenet_overlap(ev_state, tv_state):
    """The straight-road test: rectangles in ``(s, d)`` as if the road were straight."""
    return rectangles_overlap(tuple(ev_state[:3]), tv_pose(tv_state), 5.0, 2.0)


def _world_overlap(road, ev_state, tv_state):
    ev = road.ev_pose_world(*(float(v) for v in ev_state[:3]))
    tv = road.tv_pose_world(tuple(float(v) for v in tv_state))
    return rectangles_overlap(ev, tv, 5.0, 2.0)


def _circle_csv(path, radius, w_left, w_right, points=200):
    """A user track: an anticlockwise circle (``κ = 1 / radius``, turning left), shipped CSV format."""
    theta = np.linspace(0.0, 2.0 * np.pi, points, endpoint=False)
    lines = ["# x_m,y_m,w_tr_right_m,w_tr_left_m"]
    lines += [
        f"{radius * math.cos(t):.6f},{radius * math.sin(t):.6f},{w_right:.3f},{w_left:.3f}" for t in theta
    ]
    path.write_text("\n".join(lines) + "\n")
    return path


def _unexpected_warnings(caught):
    known = (  # the physical spaces the SPEC prescribes (as in test_env.py)
        "For Box action spaces, we recommend using a symmetric and normalized space",
        "A Box observation space minimum value is -infinity",
        "A Box observation space maximum value is infinity",
    )
    return [str(w.message) for w in caught if not any(k in str(w.message) for k in known)]


# --- API and determinism ---------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("scenario", "config"),
    [
        ("paper", {"track": "Monza"}),
        ("circuit", {}),
        ("circuit", {"track": "Norisring", "obs_curvature_preview": 6}),
    ],
    ids=["Monza", "circuit", "circuit-preview"],
)
def test_check_env_on_a_circuit(scenario, config):
    env = _make(scenario, **config)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped, skip_render_check=True)
    assert _unexpected_warnings(caught) == []


@pytest.mark.parametrize(("scenario", "config"), [("paper", {"track": "Monza"}), ("circuit", {})])
def test_same_seed_same_trajectory_bit_for_bit(scenario, config):
    first, second, other = (_make(scenario, **config) for _ in range(3))
    actions = _random_actions(first, 100, seed=5)
    a = _rollout(first, 7, actions)
    b = _rollout(second, 7, actions)
    c = _rollout(other, 8, actions)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1]) and a[2] == b[2]
    # The seed matters (the start on the lap, and for the preset the circuit, are drawn).
    assert a[0].shape != c[0].shape or not np.array_equal(a[0], c[0])


# --- the straight road is unchanged ----------------------------------------------------------------
def test_straight_road_explicitly_is_the_default_and_the_straight_model():
    default, explicit = _make("paper"), _make("paper", track="straight")
    assert explicit.unwrapped.config.track == "straight" and explicit.unwrapped.road is None
    rng = np.random.default_rng(3)
    actions = [np.array([rng.uniform(-3.0, 3.0), rng.uniform(-0.03, 0.03)]) for _ in range(150)]
    a, b = _rollout(default, 0, actions), _rollout(explicit, 0, actions)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1]) and a[2] == b[2]

    # And every step is the straight-road model, bit for bit: the kinematic bicycle of
    # dynamics.ev_advance, the TV's double integrator, |d| > d_max off-road, no lap time.
    env = _make("paper", track="straight")
    cfg = env.unwrapped.config
    obs, info = env.reset(seed=0)
    assert obs.shape == (8,)
    for action in actions:
        ev0, tv0 = info["ev_state"], info["tv_state"]
        obs, _, terminated, truncated, info = env.step(action)
        a_, delta = info["action_applied"]
        s, d, phi, v = ev_advance(*ev0, a_, delta, cfg.dt, cfg.substeps, cfg.l_f, cfg.l_r)
        assert np.array_equal(info["ev_state"], [s, d, wrap_angle(phi), v])
        assert np.array_equal(info["tv_state"], tv_advance(*tv0, *info["tv_action"], cfg.dt))
        assert info["off_road"] == (abs(info["ev_state"][1]) > cfg.d_max)
        assert "lap_time" not in info
        if terminated or truncated:
            break


# --- choosing the track ----------------------------------------------------------------------------
def test_unknown_track_name_lists_the_names():
    with pytest.raises(ValueError, match="Monza") as excinfo:
        _make("paper", track="Monzza")
    assert isinstance(excinfo.value, ConfigError)
    for name in ("Norisring", "Spa", "straight"):
        assert name in str(excinfo.value)


def test_missing_csv_path_is_an_error(tmp_path):
    missing = tmp_path / "nowhere" / "track.csv"
    with pytest.raises(ConfigError, match="track.csv"):
        _make("paper", track=str(missing))


def test_a_user_csv_track_works(tmp_path):
    path = _circle_csv(tmp_path / "ring.csv", radius=150.0, w_left=7.0, w_right=5.0)
    env = _make("paper", track=str(path), tv_behavior="passive", **WIDE_STEERING)
    obs, _ = env.reset(seed=0)
    road = env.unwrapped.road
    assert road is not None
    assert road.length == pytest.approx(2 * math.pi * 150.0, rel=2e-3)
    assert road.kappa(obs[0]) == pytest.approx(1 / 150.0, rel=1e-2)
    assert road.ev_limits(obs[0]) == pytest.approx((-4.0, 6.0), abs=0.05)
    for _ in range(20):  # steer round the ring at the start speed: it stays on the road
        obs, _, terminated, _, info = env.step(np.array([0.0, math.atan(4.0 / 150.0)]))
        assert not terminated and np.all(np.isfinite(obs))
    assert info["ev_state"][0] - env.unwrapped.config.track_start == pytest.approx(20 * 0.2 * 60.0, rel=1e-2)


# --- off-road per side against the local widths ----------------------------------------------------
def _asymmetric_straight_stretch(track, window=40.0, min_asymmetry=0.6, max_kappa=0.004):
    """An arc length starting a near-straight ``window`` over which ``w_left - w_right`` keeps
    one sign and is the largest (found by scanning the track)."""
    s = track.s_grid
    diff = np.asarray(track.width_left(s)) - np.asarray(track.width_right(s))
    kappa = np.abs(np.asarray(track.curvature(s)))
    n = int(window / track.ds)
    view = np.lib.stride_tricks.sliding_window_view
    straight = view(kappa, n).max(axis=1) < max_kappa  # about widths, not the Frenet terms
    asym = np.maximum(view(diff, n).min(axis=1), view(-diff, n).min(axis=1))
    asym = np.where(straight, asym, 0.0)
    i = int(np.argmax(asym))
    assert asym[i] >= min_asymmetry, "no asymmetric straight stretch on this track"
    return float(s[i])


@pytest.mark.parametrize("side", [1, -1], ids=["left", "right"])
def test_off_road_is_per_side_against_the_local_width(side):
    track = tracks.load("Monza")
    s0 = _asymmetric_straight_stretch(track)
    w_left, w_right = track.widths_at(s0)
    edge = w_left - 1.0 if side > 0 else -(w_right - 1.0)  # veh_width / 2 = 1
    cfg = {"track": "Monza", "track_start": s0, "tv_init": (1e6, 0.0, 0.0, 0.0), "tv_behavior": "passive"}
    env = _make("paper", **cfg, ev_init=(0.0, edge - side * 0.3, side * 0.02, 20.0))
    straight_limit = env.unwrapped.config.d_max  # ±(road_width / 2 - veh_width / 2) = ±5 m
    assert abs(abs(edge) - straight_limit) > 1.0  # the local edge is not the straight one
    env.reset(seed=0)
    road = env.unwrapped.road
    s = s0
    for _ in range(100):
        delta = math.atan(4.0 * road.kappa(s))  # along the (nearly straight) road, out at 0.02 rad
        _, _, terminated, _, info = env.step(np.array([0.0, delta]))
        s, d = info["ev_state"][:2]
        lo, hi = road.ev_limits(s)
        beyond = d > hi if side > 0 else d < lo
        assert info["off_road"] == beyond
        assert terminated == beyond
        if terminated:
            break
    assert info["off_road"]
    assert abs(d) < straight_limit  # the straight road's ±5 m would not have ended it
    # It ended just past this side's local limit (one step moves d by ~0.08 m), which is not
    # the other side's: the check is per side.
    assert 0.0 < (d - hi if side > 0 else lo - d) < 0.1
    assert abs(hi + lo) > 0.5


def test_wide_circuit_allows_offsets_beyond_the_straight_roads_edge():
    track = tracks.load("Norisring")
    s = track.s_grid
    w_left = np.asarray(track.width_left(s))
    kappa = np.abs(np.asarray(track.curvature(s)))
    i = int(np.argmax(np.where(kappa < 0.002, w_left, 0.0)))
    assert w_left[i] > 7.5
    d0 = 6.0  # off the straight road (d_max = 5), on this one
    env = _make(
        "paper",
        track="Norisring",
        track_start=float(s[i]),
        ev_init=(0.0, d0, 0.0, 20.0),
        tv_init=(1e6, 0.0, 0.0, 0.0),
        tv_behavior="passive",
    )
    env.reset(seed=0)
    for _ in range(5):
        _, _, terminated, _, info = env.step(np.zeros(2))
        assert not info["off_road"] and not terminated
        assert info["ev_state"][1] > env.unwrapped.config.d_max


# --- collisions in world coordinates ---------------------------------------------------------------
def _corner_pair(d, gap, v_ev, v_tv, track="Norisring", before=2.0):
    """EV and passive TV at offset ``d`` at the sharpest corner; one step, steering along the lane."""
    s_c, _ = _sharpest(tracks.load(track))
    env = _make(
        "paper",
        track=track,
        track_start=s_c - before,
        ev_init=(0.0, d, 0.0, v_ev),
        tv_init=(gap, v_tv, d, 0.0),
        tv_behavior="passive",
        **WIDE_STEERING,
    )
    obs, _ = env.reset(seed=0)
    road = env.unwrapped.road
    kappa = road.kappa(obs[0])
    delta = math.atan(4.0 * kappa / (1.0 - kappa * d))  # the lane's curvature at offset d
    _, _, terminated, _, info = env.step(np.array([0.0, delta]))
    return road, info, terminated


def test_collision_at_a_tight_corner():
    road, info, terminated = _corner_pair(d=0.0, gap=8.0, v_ev=30.0, v_tv=10.0)
    assert abs(road.kappa(info["ev_state"][0])) > 0.08  # a ~10 m radius hairpin
    assert _world_overlap(road, info["ev_state"], info["tv_state"])
    assert info["collision"] and terminated and info["step"] == 1


def test_collision_on_the_inside_where_the_frenet_rectangles_are_apart():
    # Inside a left hairpin (κ ≈ 0.08, d = +4): 7.5 m of arc length are ~7.5 (1 - κ d) ≈ 5 m of
    # road. The EV closes in from 10 m of arc (bodies apart at the start).
    road, info, _ = _corner_pair(d=4.0, gap=10.0, v_ev=10.0, v_tv=1.0, before=7.0)
    ev, tv = info["ev_state"], info["tv_state"]
    assert tv[0] - ev[0] > 7.0 and not _frenet_overlap(ev, tv)
    assert _world_overlap(road, ev, tv)
    assert info["collision"]


def test_no_collision_on_the_outside_where_the_frenet_rectangles_overlap():
    # Outside (d = -4): 4 m of arc length are 4 (1 + κ |d|) ≈ 5.8 m of road, the bodies are apart.
    road, info, _ = _corner_pair(d=-4.0, gap=5.2, v_ev=10.0, v_tv=1.0)
    ev, tv = info["ev_state"], info["tv_state"]
    assert tv[0] - ev[0] < 4.5 and _frenet_overlap(ev, tv)
    assert not _world_overlap(road, ev, tv)
    assert not info["collision"]


def _start_at_the_hairpin(d, gap):
    s_c, _ = _sharpest(tracks.load("Norisring"))
    return _make(
        "paper",
        track="Norisring",
        track_start=s_c - 2.0,
        ev_init=(0.0, d, 0.0, 1.0),
        tv_init=(gap, 1.0, d, 0.0),
        tv_behavior="passive",
    )


def test_a_start_with_overlapping_bodies_is_rejected_on_a_circuit():
    env = _start_at_the_hairpin(d=4.0, gap=7.0)  # 7 m of arc ≈ 4 m of road here
    with pytest.raises(ConfigError, match="overlaps"):
        env.reset(seed=0)


def test_a_start_with_bodies_apart_is_accepted_on_a_circuit():
    env = _start_at_the_hairpin(d=-4.0, gap=4.6)  # 4.6 m of arc ≈ 6.6 m of road here
    obs, info = env.reset(seed=0)
    assert not _world_overlap(env.unwrapped.road, info["ev_state"], info["tv_state"])


def test_collision_inside_a_tight_ring_beyond_the_near_arc_length(tmp_path):
    # Ring of radius 30 m, 29 m wide on the inside; the TV at d = 25.5 (its lane's radius is
    # 4.5 m), the EV dives in from d = 20 at 1.2 rad: after one step it is 16.6 m of arc behind
    # (> NEAR * veh_length = 15 m), which at d ≈ 24 are 16.6 (1 - κ d) ≈ 3.3 m: the bodies overlap.
    path = _circle_csv(tmp_path / "hairpin.csv", radius=30.0, w_left=29.0, w_right=4.0, points=100)
    env = _make(
        "paper",
        track=str(path),
        track_start=0.0,
        ev_init=(0.0, 20.0, 1.2, 20.0),
        tv_init=(24.0, 0.0, 25.5, 0.0),
        tv_behavior="passive",
    )
    _, info = env.reset(seed=0)
    road = env.unwrapped.road
    assert not _world_overlap(road, info["ev_state"], info["tv_state"])  # apart at the start
    _, _, _, _, info = env.step(np.zeros(2))
    ev, tv = info["ev_state"], info["tv_state"]
    assert tv[0] - ev[0] > NEAR * 5.0 and not info["off_road"]
    assert _world_overlap(road, ev, tv)
    assert info["collision"]


def test_a_lap_shorter_than_the_look_ahead_windows(tmp_path):
    path = _circle_csv(tmp_path / "small.csv", radius=12.0, w_left=5.0, w_right=5.0, points=60)
    env = _make("paper", track=str(path), tv_init=(20.0, 5.0, 0.0, 0.0), ev_init=(0.0, 0.0, 0.0, 5.0))
    assert env.unwrapped.config.tv_corner_lookahead > 2 * math.pi * 12.0  # 80 m > 75 m
    obs, _ = env.reset(seed=0)
    road = env.unwrapped.road
    assert road.corner_ahead(obs[4]) == pytest.approx(1 / 12.0, rel=0.05)  # the ring is all corner
    env.step(np.zeros(2))


def _unwrapped(poses):
    """The second pose's heading within π of the first's (the world heading jumps by 2π at the
    start line; a swept test would take that for a spin)."""
    (x0, y0, psi0), (x1, y1, psi1) = poses
    return [(x0, y0, psi0), (x1, y1, psi0 + wrap_angle(psi1 - psi0))]


def test_collision_flag_is_the_world_bodies_test_in_close_racing():
    """Over seeded circuit races with an EV that rams the TV, ``collision`` is exactly "the world
    bodies overlap at the end of the step, or in between (swept)", never the Frenet test."""
    collisions = disagreements = 0
    for seed in range(12):
        env = _make("circuit", track="Norisring" if seed % 2 else "Monza", terminate_on_collision=False)
        obs, info = env.reset(seed=seed)
        road = env.unwrapped.road
        for _ in range(60):
            ev0, tv0 = info["ev_state"], info["tv_state"]
            s, d, phi = obs[:3]
            kappa = road.kappa(s)
            delta = math.atan(4.0 * kappa) + 0.1 * (obs[6] - d) - 0.6 * phi  # chase the TV's y
            obs, _, terminated, truncated, info = env.step(np.array([10.0, delta]))
            ev, tv = info["ev_state"], info["tv_state"]
            world = _unwrapped([road.ev_pose_world(*x[:3]) for x in (ev0, ev)])
            world_tv = _unwrapped([road.tv_pose_world(tuple(x)) for x in (tv0, tv)])
            end = rectangles_overlap(world[1], world_tv[1], 5.0, 2.0)
            swept = swept_rectangles_overlap(world[0], world[1], world_tv[0], world_tv[1], 5.0, 2.0)
            if abs(tv[0] - ev[0]) < NEAR * 5.0:  # (beyond it the env does not look: see above)
                assert info["collision"] == (end or swept), (seed, info["step"])
            collisions += info["collision"]
            disagreements += info["collision"] != _frenet_overlap(ev, tv)
            if terminated or truncated:
                break
    assert collisions >= 5  # the test exercised contact
    assert disagreements >= 1  # and cases where a Frenet test would have said otherwise


# --- grip ------------------------------------------------------------------------------------------
def test_grip_limits_the_applied_steering_at_the_steps_start_speed():
    env = _make(
        "paper", track="Monza", track_start=0.0, ev_a_lat_max=15.0, tv_behavior="passive", **WIDE_STEERING
    )
    obs, info = env.reset(seed=0)
    wheelbase = 4.0
    clipped = 0
    for k in range(12):
        v0 = info["ev_state"][3]
        raw = 0.6 * (-1) ** k if k % 3 else 0.003  # full lock either way, or a tiny angle
        _, _, terminated, _, info = env.step(np.array([-8.0, raw]))  # braking: the limit changes
        applied = info["action_applied"][1]
        assert v0 * v0 * math.tan(abs(applied)) / wheelbase <= 15.0
        assert math.copysign(1.0, applied) == math.copysign(1.0, raw)
        if abs(raw) > 0.01:  # at these speeds full lock is far beyond grip: the limit, exactly
            assert v0 * v0 * math.tan(abs(applied)) / wheelbase == pytest.approx(15.0, rel=1e-9)
            clipped += 1
        else:
            assert applied == raw  # below the limit: untouched
        if terminated:
            break
    assert clipped >= 4


def test_no_grip_limit_without_ev_a_lat_max():
    env = _make("paper", track="Monza", track_start=0.0, tv_behavior="passive", **WIDE_STEERING)
    assert env.unwrapped.config.ev_a_lat_max is None
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([0.0, 0.6]))
    assert info["action_applied"][1] == 0.6


# --- the start on the lap --------------------------------------------------------------------------
def test_track_start_is_drawn_per_reset_when_unset():
    env = _make("paper", track="Monza")
    starts = {}
    for seed in (0, 1, 2, 0):
        obs, _ = env.reset(seed=seed)
        start = env.unwrapped.config.track_start
        assert start is not None and 0.0 <= start < env.unwrapped.road.length
        assert obs[0] == start + env.unwrapped.config.ev_init[0]
        assert obs[4] == start + env.unwrapped.config.tv_init[0]
        starts.setdefault(seed, start)
        assert starts[seed] == start  # same seed, same start
    assert len(set(starts.values())) == 3
    assert env.unwrapped.base_config.track_start is None  # drawn, not stored in the base config
    # and the preset draws it too
    circuit = _make("circuit", track="Monza")
    assert circuit.reset(seed=0)[0][0] != circuit.reset(seed=1)[0][0]


def test_track_start_is_fixed_when_set():
    env = _make("paper", track="Monza", track_start=1234.5, ev_init=(3.0, 0.0, 0.0, 50.0))
    for seed in (0, 1):
        obs, _ = env.reset(seed=seed)
        assert env.unwrapped.config.track_start == 1234.5
        assert obs[0] == 1234.5 + 3.0 and obs[4] == 1234.5 + 80.0
    circuit = _make("circuit", track="Monza", track_start=99.0)
    starts = {circuit.reset(seed=seed)[0][0] for seed in (0, 1)}
    assert starts == {99.0}


# --- lap time --------------------------------------------------------------------------------------
def _centre_line(kappa, d, phi):
    """Steering along the centre line: feed-forward ``atan(κ (l_f + l_r))`` + PD on ``d``, ``φ``."""
    return math.atan(kappa * 4.0) - 0.2 * d - 1.0 * phi


def _steady_cornering(kappa, d, phi):
    """The kinematic bicycle's exact steady state on the centre line of a circle, ``sin α = κ l_r``,
    ``φ = -α`` (then ``s' = v``), plus a PD about it."""
    alpha = math.asin(2.0 * kappa)
    return math.atan(2.0 * math.tan(alpha)) - 0.2 * d - 1.0 * (phi + alpha)


def _drive_a_lap(env, speed, steps, steer=_centre_line):
    """Drive at constant speed with ``steer(κ, d, φ)`` until the lap time has been reported twice."""
    obs, info = env.reset(seed=0)
    road, cfg = env.unwrapped.road, env.unwrapped.config
    start = cfg.track_start + cfg.ev_init[0]
    laps = []
    for _ in range(steps):
        s, d, phi, _ = obs[:4]
        s_before = s
        delta = steer(road.kappa(s), d, phi)
        obs, _, terminated, truncated, info = env.step(np.array([0.0, delta]))
        assert not terminated and not truncated and obs[3] == speed
        done = obs[0] - start >= road.length
        assert ("lap_time" in info) == done  # reported exactly from the step the lap completes
        laps.append((info["step"], s_before, obs[0], info.get("lap_time")))
        if done and len({lap for *_, lap in laps if lap is not None}) == 1 and laps[-2][3] is not None:
            break  # reported on two consecutive steps, with the same value: enough
    first = next(i for i, row in enumerate(laps) if row[3] is not None)
    step, s_before, s_after, lap_time = laps[first]
    # The crossing within the step: linear in s between the step's ends.
    assert (step - 1) * cfg.dt <= lap_time <= step * cfg.dt
    expected = cfg.dt * (step - 1 + (road.length - (s_before - start)) / (s_after - s_before))
    assert lap_time == pytest.approx(expected, rel=1e-12)
    assert laps[first + 1][3] == lap_time  # it stays the first lap's time
    return lap_time, road.length


def test_lap_time_on_a_real_circuit():
    speed = 20.0
    cfg = {"track": "Norisring", "track_start": 100.0, "ev_init": (0.0, 0.0, 0.0, speed)}
    env = _make(
        "paper",
        max_episode_steps=2000,
        **cfg,
        tv_init=(1e6, 0.0, 0.0, 0.0),
        tv_behavior="passive",
        **WIDE_STEERING,
    )
    lap_time, length = _drive_a_lap(env, speed, 700)
    # The car's path is not exactly the centre line (it cuts the corners by ~1 m, s' =
    # v cos(φ + α) / (1 - κ d)): measured 114.57 s against L / v = 114.80 s.
    assert lap_time == pytest.approx(length / speed, rel=5e-3)


def test_lap_time_on_a_ring_is_length_over_speed(tmp_path):
    path = _circle_csv(tmp_path / "ring.csv", radius=100.0, w_left=6.0, w_right=6.0)
    speed, radius = 20.0, 100.0
    # Steady cornering on the centre line: sin(α) = κ l_r, φ = -α (then s' = v exactly).
    alpha = math.asin(2.0 / radius)
    cfg = {"track": str(path), "track_start": 0.0, "ev_init": (0.0, 0.0, -alpha, speed)}
    env = _make(
        "paper",
        max_episode_steps=2000,
        **cfg,
        tv_init=(1e6, 0.0, 0.0, 0.0),
        tv_behavior="passive",
        **WIDE_STEERING,
    )
    lap_time, length = _drive_a_lap(env, speed, 400, steer=_steady_cornering)
    assert lap_time == pytest.approx(length / speed, abs=0.2 * 0.05)  # well within a step


def test_no_lap_time_before_a_lap():
    env = _make("circuit", track="Monza")
    env.reset(seed=0)
    for _ in range(30):
        _, _, terminated, truncated, info = env.step(np.array([0.0, 0.0]))
        assert "lap_time" not in info
        if terminated or truncated:
            break


# --- curvature preview -----------------------------------------------------------------------------
def test_curvature_preview_on_a_circuit():
    count, spacing = 7, 15.0
    env = _make("circuit", track="Spa", obs_curvature_preview=count, obs_preview_spacing=spacing)
    assert env.observation_space.shape == (8 + count,)
    obs, _ = env.reset(seed=3)
    track = env.unwrapped.road.track
    for _ in range(10):
        assert obs.shape == (8 + count,) and env.observation_space.contains(obs)
        ahead = obs[0] + spacing * np.arange(1, count + 1)
        assert obs[8:].tolist() == [track.kappa_at(s) for s in ahead]
        np.testing.assert_allclose(obs[8:], track.curvature(ahead), rtol=1e-12, atol=1e-15)
        obs, _, terminated, truncated, _ = env.step(np.array([0.0, 0.0]))
        if terminated or truncated:
            break
    assert np.any(obs[8:] != 0.0)


def test_curvature_preview_is_zero_on_the_straight_road_and_off_by_default():
    env = _make("paper", obs_curvature_preview=4)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (12,) and np.all(obs[8:] == 0.0)
    obs, *_ = env.step(np.zeros(2))
    assert obs.shape == (12,) and np.all(obs[8:] == 0.0)
    for scenario, config in (("paper", {}), ("circuit", {"track": "Monza"})):
        env = _make(scenario, **config)
        assert env.observation_space.shape == (8,)
        assert env.reset(seed=0)[0].shape == (8,)


# --- the TV on a circuit ---------------------------------------------------------------------------
def _tv_episode(seed, steps=300, track=None, ev_action=(-15.0, 0.0)):
    """A circuit-preset episode with the EV braking away behind: the TV laps on its own."""
    config = {"terminate_on_off_road": False, "terminate_on_collision": False}
    if track is not None:
        config["track"] = track
    env = _make("circuit", max_episode_steps=steps, **config)
    env.reset(seed=seed)
    inner = env.unwrapped
    rows = []
    for _ in range(steps):
        tv0 = inner._tvs[0]
        _, _, terminated, truncated, info = env.step(np.array(ev_action))
        rows.append(
            (
                tv0,
                info["tv_state"],
                inner.traffic.policies[0].behavior.vx_ref,
                inner.traffic.policies[0].behavior.d_max,
            )
        )
        if terminated or truncated:
            break
    return inner, rows


def test_tv_speed_reference_is_grip_limited_and_the_tv_respects_its_top_speed():
    for seed in range(4):
        inner, rows = _tv_episode(seed)
        road, cfg = inner.road, inner.config
        top = cfg.tv_reference_speed
        corners = 0
        for tv0, tv, vx_ref, _ in rows:
            kappa = abs(road.kappa(tv0[0]))
            grip = math.sqrt(cfg.tv_a_lat_max / kappa) if kappa > 0 else math.inf
            # The profile is tabulated at the nodes and interpolated linearly; sqrt(a / κ) is
            # convex in κ, so between nodes the table may lie above it by a hair.
            assert vx_ref <= min(top, grip, road.tv_speed(tv0[0])) * (1 + 1e-3) + 1e-9
            assert tv[1] <= top + 1e-9  # the P loop approaches its top speed from below
            corners += grip < top
        assert corners > 0  # the episode went through corners


def test_tv_corners_within_its_grip():
    """SPEC §9: the TV's speed is grip-limited, with braking before corners. The assertion is on
    the TV's *speed* (its reference is checked above): ``vx² |κ| <= tv_a_lat_max`` up to the
    loop's lag at the corner entry, 25 % slack. Measured (EV braking away, the TV alone): with
    a feed-forward of the profile along the TV's next step the peak is 12.2 m/s² for 11 over 60
    seeds (0.9 m/s above the grip speed); the plain P loop on the profile: 70 m/s²."""
    for seed in range(6):
        inner, rows = _tv_episode(seed)
        cfg, road = inner.config, inner.road
        worst = max(tv[1] ** 2 * abs(road.kappa(tv[0])) for _, tv, _, _ in rows)
        assert worst <= 1.25 * cfg.tv_a_lat_max, (seed, cfg.track, worst)


def _tv_on_road(rows, road, tol=0.0):
    for _, tv, _, _ in rows:
        lo, hi = road.ev_limits(tv[0])  # the TV's centre keeps its body on the road
        if not lo - tol <= tv[2] <= hi + tol:
            return False, (tv[0] % road.length, tv[2], lo, hi)
    return True, None


@pytest.mark.parametrize("track", ["Monza", "Catalunya"])
def test_tv_stays_on_the_road_on_its_own(track):
    """The EV brakes away: the circuit blocker laps alone (side changes into corners), and its
    centre stays within the local limits (its body on the road) at every step."""
    off = []
    for seed in range(30):
        inner, rows = _tv_episode(seed, steps=300, track=track)
        ok, where = _tv_on_road(rows, inner.road)
        if not ok:
            off.append((seed, where))
    assert off == []


class _Driver:
    """A random racer: follows the centre line towards a randomly switching lateral target,
    random throttle; pushes the TV into blocking, corners and narrow stretches."""

    def __init__(self, rng, road, low, high):
        self.rng, self.road, self.low, self.high = rng, road, low, high
        self.target = 0.0

    def __call__(self, obs):
        s, d, phi, _ = obs[:4]
        lo, hi = self.road.ev_limits(s)
        if self.rng.random() < 0.05:
            self.target = self.rng.uniform(lo + 0.5, hi - 0.5)
        delta = math.atan(4.0 * self.road.kappa(s)) - 0.05 * (d - self.target) - 0.6 * phi
        return np.clip([self.rng.uniform(-6.0, 8.0), delta], self.low, self.high)


@pytest.mark.soak
def test_tv_stays_on_the_road_over_many_circuit_races():
    """Every shipped circuit, many seeds: random actions (short episodes), a random racer and a
    braking EV (the TV laps alone); the TV's centre stays within the local limits at every step."""
    failures = []
    for seed in range(150):
        kind = seed % 3
        env = _make("circuit", max_episode_steps=400, terminate_on_off_road=kind == 0)
        obs, info = env.reset(seed=seed)
        inner = env.unwrapped
        road = inner.road
        rng = np.random.default_rng(seed)
        low, high = env.action_space.low, env.action_space.high
        driver = _Driver(rng, road, low, high)
        for _ in range(400):
            if kind == 0:
                action = rng.uniform(low, high)
            elif kind == 1:
                action = driver(obs)
            else:
                action = np.array([-15.0, 0.0])
            obs, _, terminated, truncated, info = env.step(action)
            assert np.all(np.isfinite(obs))
            x, _, y, _ = info["tv_state"]
            lo, hi = road.ev_limits(x)
            if not lo <= y <= hi:
                failures.append((seed, inner.config.track, round(x % road.length), y, lo, hi))
                break
            if terminated or truncated:
                break
    assert failures == []


# --- the circuit blocker ---------------------------------------------------------------------------
def _corner_approach(track, sign, stretch=40.0):
    """A TV position from which, for ``stretch`` m, the sharpest corner within the look-ahead
    turns the way of ``sign`` (κ > 0: left) and is sharp (|κ| > 0.02)."""
    env = _make("paper", track=track)
    env.reset(seed=0)
    road = env.unwrapped.road
    corner = np.array(road.corner_table) * sign
    n = int(stretch / road.ds)
    ok = np.lib.stride_tricks.sliding_window_view(corner, n).min(axis=1) > 0.02
    assert ok.any(), f"no such corner on {track}"
    x = float(np.argmax(ok) * road.ds)
    assert road.corner_ahead(x) * sign > 0.02
    return x


@pytest.mark.parametrize("sign", [1, -1], ids=["left-hander", "right-hander"])
def test_circuit_blocker_defends_the_inside_into_a_corner(sign):
    x = _corner_approach("Monza", sign)
    refs = {}
    for behavior in ("circuit_blocker", "multi_blocker"):
        env = _make(
            "paper",
            track="Monza",
            track_start=x - 40.0,
            ev_init=(0.0, -sign * 2.0, 0.0, 40.0),  # the EV attacks on the outside
            tv_init=(40.0, 35.0, 0.0, 0.0),
            tv_behavior=behavior,
            tv_reaction_delay=0,
        )
        obs, _ = env.reset(seed=0)
        road = env.unwrapped.road
        ys = []
        for _ in range(5):
            s, d, phi = obs[:3]
            delta = math.atan(4.0 * road.kappa(s)) - 0.2 * (d + sign * 2.0) - phi  # hold the lane
            obs, _, terminated, _, info = env.step(np.array([0.0, delta]))
            ys.append((env.unwrapped.traffic.policies[0].behavior.y_ref, info["tv_state"][2]))
            assert not terminated, info
        refs[behavior] = ys
    y_ref, y = refs["circuit_blocker"][-1]
    assert y_ref * sign > 0.5 and y * sign > 0.0  # towards the inside: the sign of κ
    assert all(r * sign > 0.0 for r, _ in refs["circuit_blocker"])
    y_ref_multi, _ = refs["multi_blocker"][-1]
    assert y_ref_multi * sign < -0.5  # the multi blocker follows the EV to the outside


def test_circuit_blocker_follows_the_ev_where_no_corner_is_ahead():
    env = _make("paper", track="Monza")
    env.reset(seed=0)
    road = env.unwrapped.road
    quiet = np.flatnonzero(np.array(road.corner_table) == 0.0)  # no sharp corner within the look-ahead
    x = float(quiet[len(quiet) // 2] * road.ds)
    assert road.corner_ahead(x) == 0.0
    refs = []
    for behavior in ("circuit_blocker", "multi_blocker"):
        env = _make(
            "paper",
            track="Monza",
            track_start=x - 40.0,
            ev_init=(0.0, 2.0, 0.0, 40.0),
            tv_init=(40.0, 35.0, 0.0, 0.0),
            tv_behavior=behavior,
            tv_reaction_delay=0,
        )
        env.reset(seed=0)
        env.step(np.zeros(2))
        refs.append(env.unwrapped.traffic.policies[0].behavior.y_ref)
    assert refs[0] == refs[1] and refs[0] > 0.5  # towards the EV, like the multi blocker


def test_circuit_blocker_is_the_multi_blocker_on_the_straight_road():
    for seed in range(6):
        multi = _make("multi_blocker")
        circuit = _make("multi_blocker", tv_behavior="circuit_blocker")
        rng = np.random.default_rng(seed)
        # steering that swings side to side, so that the blocker commits and switches
        actions = [np.array([rng.uniform(-2.0, 4.0), 0.03 * math.sin(0.3 * k + seed)]) for k in range(150)]
        a, b = _rollout(multi, seed, actions), _rollout(circuit, seed, actions)
        assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1]) and a[2] == b[2]


# --- vectorised ------------------------------------------------------------------------------------
def _circuit_env():
    return gym.make(
        "Overtake-v0", scenario="circuit", config={"track": "Norisring", "obs_curvature_preview": 3}
    )


def test_sync_vector_env_of_circuits_matches_single_envs():
    vec = gym.vector.SyncVectorEnv([_circuit_env, _circuit_env])
    singles = [_circuit_env() for _ in range(2)]
    obs, _ = vec.reset(seed=10)
    assert obs.shape == (2, 11)
    for i, env in enumerate(singles):
        np.testing.assert_array_equal(obs[i], env.reset(seed=10 + i)[0])
    actions = np.array([[1.0, 0.01], [-2.0, -0.01]])
    for _ in range(5):
        obs, rewards, *_ = vec.step(actions)
        for i, env in enumerate(singles):
            o, r, *_ = env.step(actions[i])
            np.testing.assert_array_equal(obs[i], o)
            assert rewards[i] == r
    vec.close()


def test_async_vector_env_of_circuits_steps():
    vec = gym.vector.AsyncVectorEnv([_circuit_env, _circuit_env])
    try:
        obs, _ = vec.reset(seed=3)
        assert obs.shape == (2, 11) and np.all(np.isfinite(obs))
        for _ in range(3):
            obs, rewards, *_ = vec.step(np.zeros((2, 2)))
        assert obs.shape == (2, 11) and rewards.shape == (2,) and np.all(np.isfinite(obs))
    finally:
        vec.close()
