"""Every on/off switch of the MPC agents' constraint and QP tuning rejects a value that is not a bool,
by name, when the agent is built (``agents.make``): a typo such as ``"on"`` or ``1`` never silently
means "off"."""

from __future__ import annotations

import dataclasses
import typing

import pytest

import agents
from agents.smpc.constraint_tuning import ConstraintTuning
from agents.smpc.qp_settings import QPTuning
from experiments.benchmark.families import get_family


def _switches(cls: type) -> list[str]:
    hints = typing.get_type_hints(cls)
    return [f.name for f in dataclasses.fields(cls) if hints[f.name] in (bool, bool | None)]


SWITCHES = _switches(ConstraintTuning) + _switches(QPTuning)


def test_the_switches_are_found():
    # The options tests elsewhere pin what these do; here only that each is checked.
    assert {"escape_braking", "alongside_by_braking", "way_back_inside_margin", "passed_lane"} <= set(
        SWITCHES
    )
    assert {"recover", "drop_back"} <= set(SWITCHES)


@pytest.mark.parametrize("name", SWITCHES)
@pytest.mark.parametrize("value", [1, "on"])
def test_a_switch_that_is_not_a_bool_is_rejected_by_name(name: str, value: object):
    env = get_family("circuit_train").make_env()
    with pytest.raises(ValueError, match=name):
        agents.make("gp_smpc", env, **{name: value})
    env.close()
