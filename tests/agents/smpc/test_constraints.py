"""Constraint generation: the cases A-E on hand-built geometries, levelling, tightening."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import chi2

from agents.smpc.constraints import (
    FOLLOW,
    ConstraintGenerator,
    ConstraintGeometry,
    ConstraintTuning,
    safety_rectangle,
)

N = 10
DT = 0.2


def _tv(x0: float, y0: float, vx: float = 50.0, vy: float = 0.0) -> np.ndarray:
    k = np.arange(N + 1)
    return np.column_stack([x0 + vx * DT * k, np.full(N + 1, vx), y0 + vy * DT * k, np.full(N + 1, vy)])


def _generate(ev, tv_mean, var=None, settings=None, generator=None):
    gen = generator or ConstraintGenerator(settings or ConstraintTuning())
    ev = np.asarray(ev, float)
    s_pred = ev[0] + ev[3] * DT * np.arange(1, N + 1)
    var = np.zeros_like(tv_mean) if var is None else var
    return gen, gen.generate(ev, s_pred, tv_mean, var)


def _value(row: np.ndarray, s: float, d: float) -> float:
    """Row value q_y d + q_x s + q_t (<= 0 is allowed)."""
    return row[0] * d + row[1] * s + row[2]


def test_case_a_far_away_has_no_constraint():
    _, cs = _generate([0, 0, 0, 60], _tv(80.0, 0.0))
    assert cs.case == "A"
    assert not np.any(cs.rows)


def test_case_b_left_of_tv_keeps_the_ev_left_of_the_rear_left_corner():
    ev = [0.0, 1.0, 0.0, 60.0]
    tv = _tv(45.0, -1.0)
    _, cs = _generate(ev, tv)
    assert cs.case == "B" and cs.side == "left"
    rect = cs.rectangles
    for k in range(N):
        row = cs.rows[k]
        corner_s, corner_d = rect.center_x[k] - rect.rear[k], rect.center_y[k] + rect.half_width[k]
        if cs.levelled[k]:
            assert row[0] < 0 and row[1] == 0.0, "levelled: d >= corner_d"
        else:
            assert row[0] < 0 and row[1] > 0, "inclined (pos.): d >= line rising with s"
        assert _value(row, corner_s, corner_d) == pytest.approx(0.0, abs=1e-9), "through the corner"
        assert _value(row, corner_s, corner_d - 0.5) > 0, "right of the corner: forbidden"
        if not cs.levelled[k]:
            assert _value(row, ev[0], ev[1]) <= -0.3 / np.hypot(1.0, row[1] / row[0]) + 1e-9, (
                "EV inside, with margin"
            )
    assert not cs.levelled[0] and cs.levelled[-1]


def test_case_c_right_of_tv_is_the_mirror_image():
    ev = [0.0, -1.0, 0.0, 60.0]
    _, cs = _generate(ev, _tv(45.0, 1.0))
    assert cs.case == "C" and cs.side == "right"
    rect = cs.rectangles
    row = cs.rows[0]
    corner_s, corner_d = rect.center_x[0] - rect.rear[0], rect.center_y[0] - rect.half_width[0]
    assert row[0] > 0 and row[1] > 0, "inclined (neg.): d <= line falling with s"
    assert _value(row, corner_s, corner_d) == pytest.approx(0.0, abs=1e-9)
    assert _value(row, corner_s, corner_d + 0.5) > 0
    assert _value(row, ev[0], ev[1]) < 0


def test_case_d_left_side_blocked_by_the_road_edge_plans_to_pass_right():
    ev = [0.0, 3.5, 0.0, 60.0]  # left of a TV that sits close to the left edge
    _, cs = _generate(ev, _tv(45.0, 2.5))
    assert cs.case == "D" and cs.side == "right"
    row = cs.rows[0]
    assert row[0] > 0, "an upper bound on d: pass on the right"
    assert _value(row, ev[0], ev[1]) < 0, "the current EV still satisfies it (steep enough)"
    rect = cs.rectangles
    assert _value(row, rect.center_x[0] - rect.rear[0], rect.center_y[0]) > 0, (
        "behind the TV on its line: forbidden"
    )


def test_case_e_right_side_blocked_plans_to_pass_left():
    ev = [0.0, -3.5, 0.0, 60.0]
    _, cs = _generate(ev, _tv(45.0, -2.5))
    assert cs.case == "E" and cs.side == "left"
    assert cs.rows[0, 0] < 0


def test_inclined_constraint_levels_out_once_alongside():
    ev = [0.0, 3.0, 0.0, 60.0]
    tv = _tv(12.0, -1.0)  # the rear corner (x - a_r) is already behind the EV
    _, cs = _generate(ev, tv)
    assert cs.case == "B"
    active = np.any(cs.rows != 0, axis=1)
    assert np.all(cs.levelled[active])
    assert np.allclose(cs.rows[active, 1], 0.0), "horizontal: no s coefficient"
    np.testing.assert_allclose(-cs.rows[active, 2] / cs.rows[active, 0], -1.0 + 2.5), "d >= y + b_r"


def test_steps_where_the_ev_is_predicted_ahead_have_no_constraint():
    ev = [0.0, 3.0, 0.0, 60.0]
    tv = _tv(2.0, -1.0)  # EV ahead soon: 10 m/s faster, 2 m behind the TV centre
    _, cs = _generate(ev, tv)
    s_pred = 60.0 * DT * np.arange(1, N + 1)
    ahead = s_pred >= cs.rectangles.center_x + cs.rectangles.front
    assert ahead.any()
    assert not np.any(cs.rows[ahead])


def test_side_memory_keeps_the_side_until_blocked():
    gen = ConstraintGenerator(ConstraintTuning())
    _, first = _generate([0.0, 3.5, 0.0, 60.0], _tv(45.0, 2.5), generator=gen)
    assert first.side == "right"
    # TV back in the middle, EV still left of it: without memory this would be case B again.
    _, later = _generate([2.0, 2.0, 0.0, 60.0], _tv(45.0, 0.0), generator=gen)
    assert later.side == "right" and later.case == "D"
    no_memory = ConstraintGenerator(ConstraintTuning(side_memory=False))
    _, fresh = _generate([2.0, 2.0, 0.0, 60.0], _tv(45.0, 0.0), generator=no_memory)
    assert fresh.side == "left"


def test_side_is_locked_when_close():
    gen = ConstraintGenerator(ConstraintTuning(lock_gap=7.0))
    _, cs = _generate([0.0, 1.0, 0.0, 55.0], _tv(6.0, -1.0, vx=50.0), generator=gen)
    assert cs.side == "left"
    # Now the TV is near the left edge: blocked, but the gap is below lock_gap: keep left.
    _, cs = _generate([0.0, 4.8, 0.0, 55.0], _tv(5.0, 2.0, vx=50.0), generator=gen)
    assert cs.side == "left"


def test_eta_is_the_two_dof_chi_squared_quantile():
    for beta in (0.5, 0.9, 0.95, 0.99):
        # The closed form of the 2-dof chi-squared quantile, independent of scipy.
        assert ConstraintTuning(beta=beta).eta == pytest.approx(-2.0 * np.log(1.0 - beta), rel=1e-12)
    with pytest.raises(ValueError):
        ConstraintTuning(beta=1.0)


def test_zero_variance_gives_the_untightened_rectangle():
    tv = _tv(45.0, 0.0)[1:]
    rect = safety_rectangle(60.0, tv, np.zeros_like(tv), ConstraintTuning(), ConstraintGeometry())
    np.testing.assert_allclose(rect.half_width, 2.0 + 0.5)
    np.testing.assert_allclose(rect.front, 5.0 + 3.0)
    a_tilde = 0.7 * (60.0**2 - 50.0**2) / 30.0
    np.testing.assert_allclose(rect.rear, 5.0 + a_tilde)


def test_tightening_grows_with_beta_and_sigma():
    tv = _tv(45.0, 0.0)[1:]
    var = np.tile([0.4, 0.0, 0.09, 0.0], (N, 1))
    widths = [
        safety_rectangle(60.0, tv, var, ConstraintTuning(beta=b), ConstraintGeometry()).half_width[0]
        for b in (0.5, 0.9, 0.99)
    ]
    assert widths[0] < widths[1] < widths[2]
    lengths = [
        safety_rectangle(60.0, tv, var * s, ConstraintTuning(), ConstraintGeometry()).front[0]
        for s in (0.0, 1.0, 4.0)
    ]
    assert lengths[0] < lengths[1] < lengths[2]
    rect = safety_rectangle(60.0, tv, var, ConstraintTuning(beta=0.95), ConstraintGeometry())
    eta = chi2.ppf(0.95, 2)
    # Lateral tightening uses sigma_y, longitudinal sigma_x (the brief's correction of the paper).
    np.testing.assert_allclose(rect.half_width - 2.5, 0.3 * np.sqrt(eta))
    np.testing.assert_allclose(rect.front - 8.0, np.sqrt(0.4) * np.sqrt(eta))


def _locked_after_dropping_out_of_the_lock(
    ev_speed: float, road: bool, gap: float = 9.0, **tuning: object
) -> bool:
    """Lock the side 6 m behind a TV at 20 m/s, then look again ``gap`` behind it at ``ev_speed``."""
    gen = ConstraintGenerator(ConstraintTuning(**tuning))
    road_at_tv = (np.full(N, -5.0), np.full(N, 5.0)) if road else None
    ev = np.array([0.0, 2.0, 0.0, 24.0])
    gen.generate(
        ev, 24.0 * DT * np.arange(1, N + 1), _tv(6.0, -1.0, vx=20.0), np.zeros((N + 1, 4)), road_at_tv
    )
    assert gen.locked
    ev = np.array([0.0, 2.0, 0.0, ev_speed])
    cs = gen.generate(
        ev, ev_speed * DT * np.arange(1, N + 1), _tv(gap, -1.0, vx=20.0), np.zeros((N + 1, 4)), road_at_tv
    )
    assert float(cs.rectangles.rear[0]) < gap, "the EV is outside the rear extent: only the hold can lock"
    return gen.locked


def test_with_the_option_a_lock_holds_while_the_ev_still_closes():
    # The rear extent shrinks as the EV brakes, so the gap can outgrow it while the EV still closes
    # on the TV: switching sides there is crossing right behind it (circuit 4138119192 of seed 35).
    assert _locked_after_dropping_out_of_the_lock(22.0, road=True, lock_while_closing=True)
    assert not _locked_after_dropping_out_of_the_lock(18.0, road=True, lock_while_closing=True), (
        "falling back"
    )
    assert not _locked_after_dropping_out_of_the_lock(22.0, road=True, gap=15.0, lock_while_closing=True)
    assert _locked_after_dropping_out_of_the_lock(22.0, road=False, lock_while_closing=True)
    assert not _locked_after_dropping_out_of_the_lock(22.0, road=True), "off by default"


def test_the_lock_hold_is_a_validated_option():
    with pytest.raises(ValueError, match="lock_while_closing"):
        ConstraintTuning(lock_while_closing="yes")  # type: ignore[arg-type]


def test_following_releases_the_lock_it_held_while_passing():
    # The gap choice says "no gap now" (FOLLOW) after the side was locked close behind the TV: the
    # lock must follow the geometry, or the side locked while passing outlives the pass and the gap
    # choice keeps it (and follows) for the rest of the race (circuit_spa 946156424 of seed 39).
    gen, _ = _generate(
        [0.0, 1.0, 0.0, 55.0], _tv(6.0, -1.0, vx=50.0), settings=ConstraintTuning(lock_gap=7.0)
    )
    assert gen.locked
    ev = np.array([0.0, 0.0, 0.0, 50.0])
    cs = gen.generate(ev, 50.0 * DT * np.arange(1, N + 1), _tv(25.0, 2.0), np.zeros((N + 1, 4)), side=FOLLOW)
    assert cs.case == "F"
    assert not gen.locked
    gen.generate(ev, 50.0 * DT * np.arange(1, N + 1), _tv(5.0, 2.0), np.zeros((N + 1, 4)), side=FOLLOW)
    assert gen.locked, "close behind it, following keeps the lock"
