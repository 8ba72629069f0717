"""``scripts/bench_opponents.py``: ``--prefill`` (``bench_agent.PrefilledGPSMPC``) puts the budget's points in
every opponent's GP at each reset; ``--presets``, ``--opponents`` and ``--agent-options`` time what they name."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import gymnasium as gym
import numpy as np

import gp_overtake_env  # noqa: F401  (registers Overtake-v0)

SCRIPTS = Path(__file__).resolve().parents[2] / "scripts"


def _bench_agent():  # type: ignore[no-untyped-def]
    """``scripts/bench_agent.py`` as a module (the scripts are no package)."""
    return _script("bench_agent")


def _script(name: str):  # type: ignore[no-untyped-def]
    """``scripts/<name>.py`` as a module (the scripts are no package)."""
    spec = importlib.util.spec_from_file_location(name, SCRIPTS / f"{name}.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_prefill_puts_the_points_in_every_opponents_gp_at_each_reset():
    env = gym.make("Overtake-v0", scenario="train[opponents=2]", max_episode_steps=300)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    data = (rng.normal(size=(30, 7)), 1e-3 * rng.normal(size=(30, 4)))
    agent = _bench_agent().PrefilledGPSMPC(env)
    agent.prefill = data
    for seed in (0, 1):  # a reset empties the GPs, the prefill fills them again
        agent.reset(seed=seed)
        assert [m.gp_points() for m in agent.opponent_models] == [30, 30]
    # it is the agent in every other respect: it acts, and its GPs learn on top of the points
    obs, info = env.reset(seed=1)
    for _ in range(2):  # the first transition is complete at the second step
        action = agent.act(obs, info)
        assert np.all(np.isfinite(action))
        obs, _, _, _, info = env.step(action)
    assert [m.gp_points() for m in agent.opponent_models] == [31, 31]


def test_the_presets_counts_and_options_named_are_the_ones_timed(tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(SCRIPTS))  # bench_opponents imports its sibling bench_agent
    bench = _script("bench_opponents")
    built = []
    make = bench.agents.make
    monkeypatch.setattr(
        bench.agents, "make", lambda name, env, **options: built.append(options) or make(name, env, **options)
    )
    out = tmp_path / "times.json"
    argv = [
        "--agents",
        "mpc",
        "--presets",
        "mixed_traffic",
        "--opponents",
        "2",
        "--env-steps",
        "5",
        "--episodes",
        "1",
    ]
    assert bench.main([*argv, "--agent-options", '{"relinearize_rollout": false}', "--json", str(out)]) == 0
    rows = json.loads(out.read_text())["rows"]
    assert [(r["preset"], r["K"]) for r in rows] == [("mixed_traffic", 2)]
    assert rows[0]["mpc"]["n"] > 0 and rows[0]["env_us"]["n"] == 5
    assert rows[0]["mpc"]["phases"]["qp"]["n"] == rows[0]["mpc"]["n"]  # the agent's own split, every step
    assert built == [{"relinearize_rollout": False}]
