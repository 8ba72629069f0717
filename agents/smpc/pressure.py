"""Pressure while following: behind one opponent that leaves no side open on a circuit.

Case F (:mod:`agents.smpc.constraints`) keeps the EV behind an opponent whose rectangle leaves
neither side ``block_margin`` of room, and its speed reference is the followed car's speed
(:func:`~agents.smpc.follow_speed.follow_speed`). Against a blocker that mirrors the EV's lateral
position with no delay and no commitment — a proportional-derivative blocker, not one of the
built-in behaviours — that is a deadlock: the EV holds the gap at which it fell in (35–40 m) on
the centre line, the blocker holds the centre line in front of it, and both sides stay shut for
the rest of the race (measured, 0.12.4: ``gp_smpc`` timed out in 6–7 of 40 circuit episodes
against each of three such blockers, while ``rule``, which feints, passed 36–37).

What a racing driver does there, and what this does (one opponent, on a circuit):

* **show a wheel**, only while both sides are shut (and, with ``probe_gap``, the EV is within that
  of the opponent) — the plan's lateral reference moves ``probe_offset`` to one side of the
  opponent's predicted line (the side with more room when the case begins; kept until it ends, or
  the EV weaves and the blocker just stays in the middle). The follow rows keep the EV behind the
  rectangle wherever it is sideways, so this costs no safety margin. A blocker that follows the EV
  to that side opens the other one, and the gap choice takes it;
* **close up**, in every case F — the speed reference may close on the follow bound as fast as
  braking at ``approach_decel`` can take back before it (the several-opponent case closes so at
  half the EV's braking; gentle here: the one-opponent follow was kept at the followed car's speed
  because closing that fast ran it off the road braking into corners, ``circuit_monza`` 459389182
  and 524118925 of seed 3).

An opponent that really leaves no room (a wide car on a narrow stretch) is unaffected: the EV
drives a little to one side behind it, closer than before.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from agents.smpc.constraints import ConstraintSet
from agents.validation import check_bool, check_real

PROBE_EDGE_MARGIN = 0.5
"""[m] The probe's lateral reference stays this far inside the stage's road bounds."""


@dataclass(frozen=True)
class PressureTuning:
    """Option group ``pressure`` of the MPC agents (:mod:`agents.smpc.pressure`)."""

    follow_pressure: bool | None = None
    """Close up while following one opponent, and show a wheel while it leaves no side open.
    ``None``: on circuits with one opponent (the straight road has no case F with one)."""
    probe_offset: float = 2.0
    """[m] How far to the side of the opponent's predicted line the lateral reference moves."""
    probe_gap: float | None = None
    """[m] Show a wheel only this close behind the opponent (``x - s``); ``None``: wherever case F
    holds. Measured at 25 m (0.12.5, README): fewer time limits passed, and no fewer collisions."""
    approach_decel: float = 1.5
    """[m/s²] Close on the follow bound no faster than braking at this can take back (0: hold the gap)."""

    def __post_init__(self) -> None:
        if self.follow_pressure is not None:
            check_bool("follow_pressure", self.follow_pressure)
        check_real("probe_offset", self.probe_offset, low=0.0)
        if self.probe_gap is not None:
            check_real("probe_gap", self.probe_gap, low=0.0)
        check_real("approach_decel", self.approach_decel, low=0.0)


class FollowPressure:
    """The per-episode state of the probe: which side it shows (see the module doc)."""

    def __init__(self, tuning: PressureTuning, block_margin: float) -> None:
        self.tuning = tuning
        self.block_margin = block_margin
        self.sign = 0.0
        """+1: probing left, -1: right, 0: not probing."""

    def reset(self) -> None:
        self.sign = 0.0

    def shut(self, cons: ConstraintSet) -> bool:
        """Case F with neither side ``block_margin`` of room: the deadlock this breaks."""
        return cons.case == "F" and max(cons.rooms) < self.block_margin

    def lateral_reference(
        self, cons: ConstraintSet, d_lo: np.ndarray, d_hi: np.ndarray, gap: float = 0.0
    ) -> np.ndarray | None:
        """``(N,)`` the plan's lateral reference at steps ``1..N``, or ``None`` (the spec's).

        ``d_lo, d_hi (N,)``: the stages' road bounds of the EV's centre; ``gap``: the opponent's lead
        ``x - s`` [m] (only ``probe_gap`` reads it).
        """
        limit = self.tuning.probe_gap
        if not self.shut(cons) or self.tuning.probe_offset <= 0.0 or (limit is not None and gap > limit):
            self.sign = 0.0
            return None
        if self.sign == 0.0:
            room_left, room_right = cons.rooms
            self.sign = 1.0 if room_left >= room_right else -1.0
        target = cons.rectangles.center_y + self.sign * self.tuning.probe_offset
        lo, hi = d_lo + PROBE_EDGE_MARGIN, d_hi - PROBE_EDGE_MARGIN
        return np.clip(target, np.minimum(lo, hi), np.maximum(lo, hi))
