"""TV behaviours: the paper's one-commit blocker, the other opponents, and staying on the road."""

import math

import numpy as np
import pytest

from gp_overtake_env import opponents
from gp_overtake_env.config import TV_BEHAVIORS, OvertakeConfig
from gp_overtake_env.dynamics import tv_step
from gp_overtake_env.opponents import LateralGovernor, make_behavior

D_MAX = 5.0


def simulate(config, ev_d, ev_s=None, steps=None):
    """Run a behaviour against a scripted EV: ``ev_d[k]`` (and ``ev_s[k]``) at step ``k``.

    Returns dict of arrays: y_ref[k] used at step k, TV states after step k (x, vx, y, vy), u[k].
    """
    steps = len(ev_d) if steps is None else steps
    ev_s = np.zeros(steps) if ev_s is None else ev_s  # far behind by default
    behavior = make_behavior(config)
    tv = tuple(config.tv_init)
    behavior.reset(tv, (float(ev_s[0]), float(ev_d[0]), 0.0, 60.0))
    out = {"y_ref": [], "tv": [], "u": []}
    for k in range(steps):
        ev = (float(ev_s[k]), float(ev_d[k]), 0.0, 60.0)
        u = behavior.control(ev, tv)
        out["y_ref"].append(behavior.y_ref)
        out["u"].append(u)
        tv = tuple(float(z) for z in tv_step(tv, u, config.dt))
        out["tv"].append(tv)
    res = {key: np.array(val) for key, val in out.items()}
    res["y"], res["vy"], res["vx"] = res["tv"][:, 2], res["tv"][:, 3], res["tv"][:, 1]
    res["behavior"] = behavior
    return res


def ramp(points, steps):
    """Piecewise-linear EV lateral profile through ``points = [(step, d), ...]``."""
    ks, ds = zip(*points, strict=True)
    return np.interp(np.arange(steps), ks, ds)


# --- paper blocker --------------------------------------------------------------------------
@pytest.mark.parametrize("side", [1.0, -1.0])
def test_paper_blocker_moves_towards_the_evs_side(side):
    cfg = OvertakeConfig(tv_init=(80.0, 50.0, 0.0, 0.0))
    res = simulate(cfg, np.full(40, 3.0 * side))
    assert res["behavior"].direction == side
    assert res["y"][-1] * side > 2.5  # close to the EV's d = 3
    assert np.all(np.diff(res["y"]) * side >= 0.0)


@pytest.mark.parametrize("mirror", [1.0, -1.0])
def test_paper_blocker_commits_once_and_never_swings_back(mirror):
    """EV goes left then right: y_ref and y stay monotone in the committed direction.

    The saturated feedback overshoots its reference (the TV ends above the EV's largest d): a
    reference-only ratchet would then track back; the ratchet on the TV's own y forbids it.
    """
    cfg = OvertakeConfig(tv_init=(80.0, 50.0, -2.5 * mirror, 0.0))
    ev_d = mirror * ramp([(0, 0.0), (5, 0.0), (17, 3.0), (35, -4.0), (150, -4.0)], 150)
    res = simulate(cfg, ev_d)
    assert res["behavior"].direction == mirror
    assert np.all(np.diff(res["y_ref"]) * mirror >= 0.0), "y_ref swung back"
    assert np.all(np.diff(res["y"]) * mirror >= 0.0), "the TV swung back"
    assert (res["y"] * mirror).max() > 3.0 + 0.3  # the overshoot past the EV's largest d happened
    assert res["behavior"].switches == 0


def test_paper_blocker_ignores_small_offsets_until_it_commits():
    cfg = OvertakeConfig(tv_init=(80.0, 50.0, 1.0, 0.0))
    res = simulate(cfg, np.full(30, 1.0 + 0.5 * cfg.tv_commit_threshold))
    assert res["behavior"].direction == 0
    assert np.all(res["y"] == 1.0) and np.all(res["vy"] == 0.0)


@pytest.mark.parametrize("behavior", ["paper_blocker", "multi_blocker", "late_blocker"])
def test_blocker_drives_straight_once_passed(behavior):
    """After the EV passes, |vy| decays monotonically and the TV never reverses laterally."""
    cfg = OvertakeConfig(tv_behavior=behavior, tv_init=(80.0, 50.0, -2.5, 0.0), tv_block_gap=1000.0)
    steps, pass_step = 60, 12
    ev_s = np.where(np.arange(steps) < pass_step, 0.0, 1e4)
    ev_d = ramp([(0, 0.0), (10, 4.0), (30, -4.0), (60, -4.0)], steps)
    res = simulate(cfg, ev_d, ev_s)
    vy_pass = res["vy"][pass_step - 1]
    assert vy_pass > 0.5  # it was moving left, fast, when passed
    after = res["vy"][pass_step - 1 :]
    assert np.all(np.diff(np.abs(after)) <= 0.0)
    assert np.all(after >= 0.0)
    assert abs(after[-1]) < 0.01
    assert np.all(np.diff(res["y"][pass_step - 1 :]) >= 0.0)
    np.testing.assert_array_equal(res["y_ref"][pass_step:], res["y"][pass_step - 1 : -1])  # own y


@pytest.mark.parametrize("behavior", TV_BEHAVIORS)
def test_tv_inputs_within_bounds(behavior):
    rng = np.random.default_rng(0)
    cfg = OvertakeConfig(
        tv_behavior=behavior, tv_u_min=(-3.0, -0.3), tv_u_max=(2.0, 0.25), tv_vx_ref=30.0, tv_block_gap=1e4
    )
    res = simulate(cfg, rng.uniform(-6, 6, size=300))
    u = res["u"]
    assert np.all(u >= np.array(cfg.tv_u_min)) and np.all(u <= np.array(cfg.tv_u_max))
    assert np.any(u[:, 0] == -3.0)  # the speed change saturated ux
    if behavior != "passive":
        assert np.any(np.abs(u[:, 1]) >= 0.25)


# --- staying on the road ----------------------------------------------------------------------
def _random_ev_profile(rng, steps):
    kind = rng.integers(4)
    if kind == 0:
        return rng.uniform(-6, 6, size=steps)  # jumps anywhere
    if kind == 1:  # bang-bang side switches
        return 6.0 * np.sign(np.sin(np.arange(steps) / rng.uniform(1, 10) + rng.uniform(0, 6)))
    if kind == 2:  # one far switch
        return np.where(np.arange(steps) < rng.integers(1, 40), -6.0, 6.0) * rng.choice([-1, 1])
    return np.clip(np.cumsum(rng.normal(0.0, 1.0, size=steps)) + rng.uniform(-2, 2), -6, 6)  # random walk


@pytest.mark.parametrize("behavior", TV_BEHAVIORS)
def test_every_behaviour_stays_on_the_road(behavior):
    worst = 0.0
    for seed in range(150):
        rng = np.random.default_rng(seed)
        cfg = OvertakeConfig(
            tv_behavior=behavior,
            tv_init=(60.0, 50.0, rng.uniform(-4.5, 4.5), 0.0),
            tv_max_switches=int(rng.integers(0, 8)),
            tv_reaction_delay=int(rng.integers(0, 6)),
            tv_block_gap=rng.uniform(5, 80),
            tv_weave_amplitude=rng.uniform(0.5, 4.5),
            tv_weave_period=rng.uniform(2, 25),
            tv_weave_phase=rng.uniform(0, 2 * math.pi),
        )
        steps = 300
        ev_s = np.minimum(np.arange(steps) * 0.5, 59.0) + np.where(np.arange(steps) > 250, 1e3, 0.0)
        res = simulate(cfg, _random_ev_profile(rng, steps), ev_s)
        worst = max(worst, np.abs(res["y"]).max())
        assert np.abs(res["y"]).max() <= D_MAX, f"seed {seed}: TV left the road"
        assert np.abs(res["y_ref"]).max() <= D_MAX
    if behavior in ("paper_blocker", "multi_blocker"):
        assert worst > D_MAX - 0.5  # the runs did push it towards the edge


def test_far_reference_needs_the_governor(monkeypatch):
    """A 9 m blocking step: without the reference governor the saturated TV leaves the road."""
    cfg = OvertakeConfig(tv_init=(80.0, 50.0, -4.5, 0.0))
    ev_d = np.full(100, 6.0)
    governed = simulate(cfg, ev_d)
    assert governed["y"].max() <= D_MAX
    assert governed["y"].max() > 4.4  # it still blocks all the way to its reference limit
    assert np.all(np.diff(governed["y"]) >= 0.0)
    monkeypatch.setattr(LateralGovernor, "__call__", lambda self, target, safe, tv, ratchet: target)
    ungoverned = simulate(cfg, ev_d)
    assert ungoverned["y"].max() > D_MAX + 1.0


def test_governor_does_not_touch_the_paper_like_interior(monkeypatch):
    """Away from the road edge the blockers are exactly the SPEC's law (no governor effect)."""
    profiles = [
        ramp([(0, 0.0), (5, 0.0), (17, 3.0), (30, -3.0), (150, -3.0)], 150),
        ramp([(0, 0.0), (3, 0.0), (10, 3.5), (150, 3.5)], 150),
        ramp([(0, 0.0), (20, 2.0), (150, 2.0)], 150),
    ]
    configs = [OvertakeConfig(), OvertakeConfig(tv_behavior="multi_blocker", tv_max_switches=3)]
    runs = [simulate(c, p)["tv"] for c in configs for p in profiles]
    monkeypatch.setattr(LateralGovernor, "__call__", lambda self, target, safe, tv, ratchet: target)
    plain = [simulate(c, p)["tv"] for c in configs for p in profiles]
    for a, b in zip(runs, plain, strict=True):
        np.testing.assert_array_equal(a, b)


def test_governor_table_is_conservative():
    """Whenever the fast table look-up says "safe", the exact prediction agrees."""
    cfg = OvertakeConfig()
    gov = LateralGovernor(cfg, 50.0)
    rng = np.random.default_rng(0)
    says_safe = says_unsafe = 0
    for _ in range(4000):
        y, vy = rng.uniform(-5, 5), rng.uniform(-2.9, 2.9)
        ref = rng.uniform(-4.5, 4.5)
        ratchet = 1 if ref > y else -1
        verdict = gov.table_verdict(ref, (0.0, 50.0, y, vy))
        if verdict is None:
            continue
        if verdict:
            says_safe += 1
            assert gov.stays_on_road(ref, (0.0, 50.0, y, vy), ratchet), (ref, y, vy)
        else:
            says_unsafe += 1
    assert says_safe > 500 and says_unsafe > 500


# --- other opponents -----------------------------------------------------------------------
def test_multi_blocker_switches_side_up_to_its_limit():
    """EV: left, right, left, right. With 2 switches the TV follows the first three moves only."""
    cfg = OvertakeConfig(
        tv_behavior="multi_blocker", tv_init=(80.0, 50.0, 0.0, 0.0), tv_max_switches=2, tv_reaction_delay=0
    )
    ev_d = ramp(
        [(0, 3.0), (40, 3.0), (45, -3.0), (90, -3.0), (95, 3.0), (140, 3.0), (145, -3.0), (200, -3.0)], 200
    )
    res = simulate(cfg, ev_d)
    y = res["y"]
    assert y[39] > 2.5  # left
    assert y[89] < -2.5  # switched right
    assert y[139] > 2.5  # switched left again
    assert res["behavior"].switches == 2
    assert y[-1] > 2.5  # no third switch: stays left
    assert np.all(np.diff(y[139:]) >= -1e-12)
    # The paper blocker with the same EV never switches.
    paper = simulate(OvertakeConfig(tv_init=(80.0, 50.0, 0.0, 0.0)), ev_d)
    assert paper["behavior"].switches == 0 and paper["y"].min() >= 0.0


@pytest.mark.parametrize("delay", [0, 1, 3, 5])
def test_multi_blocker_reacts_with_the_configured_delay(delay):
    cfg = OvertakeConfig(tv_behavior="multi_blocker", tv_init=(80.0, 50.0, 0.0, 0.0), tv_reaction_delay=delay)
    move = 6
    ev_d = np.where(np.arange(30) < move, 0.0, 2.0)
    res = simulate(cfg, ev_d)
    first = int(np.argmax(res["y_ref"] != 0.0))
    assert first == move + delay
    assert np.all(res["y"][: move + delay] == 0.0)


def test_late_blocker_holds_its_line_until_the_gap_closes():
    cfg = OvertakeConfig(tv_behavior="late_blocker", tv_init=(80.0, 50.0, -2.0, 0.0), tv_block_gap=20.0)
    steps = 60
    k = np.arange(steps)
    gap = 60.0 - k  # the gap x - s the TV sees at step k (it drives at 50 m/s)
    ev_s = 80.0 + 50.0 * cfg.dt * k - gap
    res = simulate(cfg, np.full(steps, 3.0), ev_s)
    start = int(np.argmax(gap < cfg.tv_block_gap))
    assert start == 41
    np.testing.assert_allclose(res["tv"][:, 0], 80.0 + 50.0 * cfg.dt * (k + 1))
    assert np.all(res["y_ref"][:start] == -2.0) and np.all(res["y"][:start] == -2.0)
    assert res["y_ref"][start] > -2.0  # starts blocking at once
    assert res["y"][-1] > 0.0


def test_weaver_is_sinusoidal_and_ignores_the_ev():
    amp, period, phase = 1.0, 12.0, 0.7
    cfg = OvertakeConfig(
        tv_behavior="weaver",
        tv_init=(80.0, 50.0, 0.5, 0.0),
        tv_weave_amplitude=amp,
        tv_weave_period=period,
        tv_weave_phase=phase,
    )
    steps = 300
    rng = np.random.default_rng(0)
    a = simulate(cfg, rng.uniform(-5, 5, size=steps))
    b = simulate(cfg, np.full(steps, 4.0), ev_s=np.linspace(0, 300, steps))
    np.testing.assert_array_equal(a["tv"], b["tv"])  # the EV does not matter
    t = cfg.dt * np.arange(steps)
    np.testing.assert_allclose(a["y_ref"], 0.5 + amp * np.sin(2 * np.pi * t / period + phase), atol=1e-12)
    # The TV follows it: after the transient its y is a sinusoid of that period.
    y = a["y"][60:] - a["y"][60:].mean()
    tt = t[60:]
    basis = np.column_stack([np.sin(2 * np.pi * tt / period), np.cos(2 * np.pi * tt / period)])
    coef, *_ = np.linalg.lstsq(basis, y, rcond=None)
    residual = y - basis @ coef
    assert np.hypot(*coef) > 0.5 * amp
    assert np.std(residual) < 0.05 * np.std(y)


def test_passive_holds_line_and_speed():
    cfg = OvertakeConfig(tv_behavior="passive", tv_init=(80.0, 45.0, 1.5, 0.0))
    rng = np.random.default_rng(0)
    res = simulate(cfg, rng.uniform(-5, 5, size=200), ev_s=np.linspace(0, 400, 200))
    assert np.all(res["y"] == 1.5) and np.all(res["vy"] == 0.0) and np.all(res["vx"] == 45.0)
    np.testing.assert_allclose(np.diff(res["tv"][:, 0]), 45.0 * cfg.dt)


def test_reset_forgets_the_previous_episode():
    cfg = OvertakeConfig(tv_behavior="multi_blocker", tv_max_switches=1)
    behavior = make_behavior(cfg)
    tv = cfg.tv_init
    behavior.reset(tv, cfg.ev_init)
    for d in (3.0, 3.0, -4.0, -4.0, -4.0):
        behavior.control((0.0, d, 0.0, 60.0), tv)
    assert behavior.direction != 0
    behavior.reset(tv, cfg.ev_init)
    assert behavior.direction == 0 and behavior.switches == 0 and behavior.y_ref == -2.5
    assert not behavior.passed and behavior.step_count == 0 and len(behavior.ev_d_history) == 0


def test_every_behaviour_name_is_registered():
    assert set(opponents.BEHAVIORS) == set(TV_BEHAVIORS)
    for name in TV_BEHAVIORS:
        assert isinstance(make_behavior(OvertakeConfig(tv_behavior=name)), opponents.TVBehavior)
