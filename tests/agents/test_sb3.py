"""The stable-baselines3 adapter (``agents.sb3``): shipped models, the exact mappings, errors."""

from __future__ import annotations

import json
import sys
import zipfile

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import agents  # noqa: E402
import gp_overtake_env  # noqa: E402, F401  (registers Overtake-v0)
from agents import sb3  # noqa: E402
from agents.episode import run_episode  # noqa: E402
from gp_overtake_env.wrappers import make_rl_env  # noqa: E402


# --- the shipped models ------------------------------------------------------------------------
@pytest.mark.parametrize("algo", sb3.ALGOS)
def test_shipped_model_is_small_and_documented(algo):
    path = sb3.default_model_path(algo)
    assert path.is_file(), f"shipped model missing: {path}"
    assert path.stat().st_size < 5e6
    meta = json.loads(path.with_suffix(".json").read_text())
    assert meta["algo"] == algo
    for key in ("hyperparameters", "timesteps", "wall_time_s", "seed", "scenario_mix", "versions"):
        assert key in meta
    assert "replay_buffer" not in zipfile.ZipFile(path).namelist()


@pytest.mark.parametrize("algo", sb3.ALGOS)
def test_shipped_model_acts_deterministically_within_bounds(algo):
    env = gym.make("Overtake-v0", scenario="blocking")
    agent = agents.make(algo, env)
    assert isinstance(agent, sb3.PPOAgent if algo == "ppo" else sb3.SACAgent)
    first = run_episode(env, agent, seed=7)
    model = agent.model
    second = run_episode(env, agent, seed=7)
    assert agent.model is model  # loaded once, reset keeps it
    assert first.actions.dtype == np.float64 and first.actions.shape[1] == 2
    np.testing.assert_array_equal(first.actions, second.actions)  # bitwise
    low, high = env.action_space.low, env.action_space.high
    assert np.all(first.actions >= low) and np.all(first.actions <= high)
    # The env did not have to clip anything.
    np.testing.assert_array_equal(first.applied, first.actions)


@pytest.mark.parametrize("algo", sb3.ALGOS)
def test_shipped_model_overtakes_a_passive_car(algo):
    env = gym.make("Overtake-v0", scenario="passive")
    agent = agents.make(algo, env)
    outcomes = [run_episode(env, agent, seed).outcome for seed in range(5)]
    assert outcomes.count("overtaken") >= 4, outcomes


def test_model_is_loaded_lazily_and_once(monkeypatch):
    calls = []
    real = sb3.load_model
    monkeypatch.setattr(sb3, "load_model", lambda algo, path: calls.append(path) or real(algo, path))
    env = gym.make("Overtake-v0", scenario="blocking")
    agent = agents.make("ppo", env)
    assert calls == []
    run_episode(env, agent, seed=0)
    run_episode(env, agent, seed=1)
    assert len(calls) == 1


# --- the adapter's mappings are the wrappers' ---------------------------------------------------
@pytest.mark.parametrize("scenario", ["blocking", "noisy", "weaver"])
def test_adapter_matches_the_rl_wrappers_along_an_episode(scenario):
    raw = gym.make("Overtake-v0", scenario=scenario)
    wrapped = make_rl_env(scenario)
    agent = agents.make("ppo", raw)
    rng = np.random.default_rng(0)
    for seed in range(3):
        obs, _ = raw.reset(seed=seed)
        wobs, _ = wrapped.reset(seed=seed)
        agent.reset(seed=seed)
        for _ in range(40):
            np.testing.assert_array_equal(agent.observation(obs), wobs)
            assert agent.observation(obs).dtype == wobs.dtype == np.float32
            u = rng.uniform(-1, 1, 2).astype(np.float32)  # SB3 hands the env float32 actions
            physical = agent.to_physical(u)
            np.testing.assert_array_equal(physical, wrapped.action(u))
            obs, _, term, trunc, _ = raw.step(physical)
            wobs, _, wterm, wtrunc, _ = wrapped.step(u)
            assert (term, trunc) == (wterm, wtrunc)
            if term or trunc:
                break


def test_adapter_maps_random_states_and_actions_exactly():
    raw = gym.make("Overtake-v0", scenario="blocking")
    wrapped = make_rl_env("blocking")
    raw.reset(seed=0)
    wrapped.reset(seed=0)
    agent = agents.make("sac", raw)
    rng = np.random.default_rng(1)
    obs_wrapper = wrapped.env  # the RelativeObservation layer
    for _ in range(200):
        state = np.concatenate(
            [rng.uniform(-50, 500, 1), rng.uniform(-8, 8, 1), rng.uniform(-np.pi, np.pi, 1), rng.uniform(0, 90, 1),
             rng.uniform(-50, 500, 1), rng.uniform(0, 80, 1), rng.uniform(-8, 8, 1), rng.uniform(-3, 3, 1)]
        )  # fmt: skip
        np.testing.assert_array_equal(agent.observation(state), obs_wrapper.observation(state))
        for u in (rng.uniform(-1, 1, 2), rng.uniform(-1, 1, 2).astype(np.float32)):
            np.testing.assert_array_equal(agent.to_physical(u), wrapped.action(u))
    for u, expected in (([-1, -1], raw.action_space.low), ([1, 1], raw.action_space.high)):
        np.testing.assert_allclose(agent.to_physical(np.array(u, dtype=np.float32)), expected, atol=1e-12)


# --- errors ------------------------------------------------------------------------------------
def test_missing_model_file_raises_file_not_found(tmp_path):
    env = gym.make("Overtake-v0")
    missing = tmp_path / "nope.zip"
    with pytest.raises(FileNotFoundError, match=r"nope\.zip.*gp-overtake train --algo sac"):
        agents.make("sac", env, model_path=str(missing))


def test_missing_sb3_raises_import_error_with_install_hint(monkeypatch):
    monkeypatch.setitem(sys.modules, "stable_baselines3", None)
    env = gym.make("Overtake-v0")
    with pytest.raises(ImportError, match=r"pip install 'gp-overtake\[rl\]'"):
        agents.make("ppo", env)


def test_unknown_option_is_rejected():
    with pytest.raises(ValueError, match="model_path"):
        agents.make("ppo", gym.make("Overtake-v0"), temperature=1.0)


# --- circuits: the road features and the circuit models ----------------------------------------
def _untrained_model(
    tmp_path, algo: str, track_preview: int, scenario: str = "circuit", slots: int = 0, name: str = ""
):
    """An untrained SB3 model of that observation (its mapping is what is under test), saved as
    ``<name>.zip`` (default ``<algo>_circuit``); with ``slots`` also the JSON record training writes."""
    sb3_lib = sb3.import_sb3()
    env = make_rl_env(scenario, track_preview=track_preview, opponent_slots=slots)
    model = getattr(sb3_lib, sb3.SB3_CLASSES[algo])("MlpPolicy", env, seed=0, device="cpu", **(
        {"n_steps": 8, "batch_size": 8} if algo == "ppo" else {"buffer_size": 10, "learning_starts": 1}
    ))  # fmt: skip
    path = tmp_path / f"{name or algo + '_circuit'}.zip"
    model.save(path)
    if slots:
        path.with_suffix(".json").write_text(
            json.dumps({"track_preview": track_preview, "opponent_slots": slots})
        )
    return path


@pytest.mark.parametrize("algo", sb3.ALGOS)
def test_adapter_matches_the_circuit_wrapper_along_an_episode(tmp_path, algo):
    path = _untrained_model(tmp_path, algo, track_preview=5)
    raw = gym.make("Overtake-v0", scenario="circuit")
    wrapped = make_rl_env("circuit", track_preview=5)
    _assert_adapter_matches_wrapper(raw, wrapped, agents.make(algo, raw, model_path=str(path)), 16)


def _assert_adapter_matches_wrapper(raw, wrapped, agent, size: int) -> None:
    """Along three episodes of random actions the adapter's observation is the wrapper's, bit for bit."""
    rng = np.random.default_rng(0)
    for seed in range(3):
        obs, _ = raw.reset(seed=seed)
        wobs, _ = wrapped.reset(seed=seed)
        agent.reset(seed=seed)
        assert wobs.shape == (size,)
        for _ in range(30):
            np.testing.assert_array_equal(agent.observation(obs), wobs)
            u = rng.uniform(-1, 1, 2).astype(np.float32)
            obs, _, term, trunc, _ = raw.step(agent.to_physical(u))
            wobs, _, wterm, wtrunc, _ = wrapped.step(u)
            assert (term, trunc) == (wterm, wtrunc)
            if term or trunc:
                break


def test_the_default_model_follows_the_episodes_road(tmp_path, monkeypatch):
    assert sb3.default_model_path("ppo", circuit=True).name == "ppo_circuit.zip"
    assert sb3.default_model_path("sac").name == "sac.zip"
    monkeypatch.setattr(sb3, "MODELS_DIR", tmp_path)
    env = gym.make("Overtake-v0", scenario="circuit")
    env.reset(seed=0)  # the preset draws the circuit at reset
    with pytest.raises(FileNotFoundError, match=r"ppo_circuit\.zip.*gp-overtake train --algo ppo --circuit"):
        agents.make("ppo", env)
    _untrained_model(tmp_path, "ppo", track_preview=2)
    agent = agents.make("ppo", env)
    assert agent.model_path == tmp_path / "ppo_circuit.zip"
    straight = gym.make("Overtake-v0", scenario="blocking")
    with pytest.raises(FileNotFoundError, match=r"ppo\.zip.*--algo ppo` "):
        agents.make("ppo", straight)
    assert agent.observation(np.zeros(8)).shape == (13,)  # 8 + 3 + 2: read off the model


def test_a_model_of_no_relative_observation_size_is_refused():
    for size, preview in ((8, 0), (12, 1), (23, 12)):
        assert sb3.track_preview_of(size) == preview
    for size in (7, 9, 11):
        with pytest.raises(ValueError, match="RelativeObservation"):
            sb3.track_preview_of(size)


@pytest.mark.parametrize("algo", [a for a in sb3.ALGOS if sb3.default_model_path(a, circuit=True).is_file()])
def test_shipped_circuit_model_is_documented_and_races_a_circuit(algo):
    path = sb3.default_model_path(algo, circuit=True)
    assert path.stat().st_size < 5e6 and "replay_buffer" not in zipfile.ZipFile(path).namelist()
    meta = json.loads(path.with_suffix(".json").read_text())
    assert meta["algo"] == algo and meta["scenario_mix"] == {"circuit": 1.0}
    env = gym.make("Overtake-v0", scenario="circuit", max_episode_steps=300)
    env.reset(seed=0)
    agent = agents.make(algo, env)
    assert agent.model_path == path
    assert agent.model.observation_space.shape == (11 + meta["track_preview"],)
    outcomes = [run_episode(env, agent, seed).outcome for seed in range(10)]
    # a broken road mapping (a flipped curvature, a wrong edge) sends it off the road in nearly every episode
    assert outcomes.count("overtaken") >= 5 and outcomes.count("off_road") <= 3, outcomes


# --- several opponents: the traffic models ---------------------------------------------------------
def _untrained_traffic_model(tmp_path, algo: str, slots: int, name: str):
    """An untrained model of the several-opponent observation, with its JSON record."""
    return _untrained_model(tmp_path, algo, 0, scenario="train", slots=slots, name=name)


@pytest.mark.parametrize("algo", sb3.ALGOS)
def test_adapter_matches_the_traffic_wrapper_along_an_episode(tmp_path, algo):
    path = _untrained_traffic_model(tmp_path, algo, slots=4, name=f"{algo}_traffic")
    raw = gym.make("Overtake-v0", scenario="train", max_episode_steps=300)
    wrapped = make_rl_env("train", opponent_slots=4, max_episode_steps=300)
    _assert_adapter_matches_wrapper(raw, wrapped, agents.make(algo, raw, model_path=str(path)), 27)
    # the same slots model races one opponent too
    one = gym.make("Overtake-v0", scenario="blocking")
    assert run_episode(one, agents.make(algo, one, model_path=str(path)), seed=0).outcome


def test_the_default_model_follows_the_opponents_and_a_one_opponent_model_refuses_traffic(
    tmp_path, monkeypatch
):
    assert sb3.default_model_path("ppo", traffic=True).name == "ppo_traffic.zip"
    assert sb3.default_model_path("sac", circuit=True, traffic=True).name == "sac_circuit_traffic.zip"
    monkeypatch.setattr(sb3, "MODELS_DIR", tmp_path)
    traffic = gym.make("Overtake-v0", scenario="train")
    with pytest.raises(FileNotFoundError, match=r"ppo_traffic\.zip.*--algo ppo --traffic`"):
        agents.make("ppo", traffic)
    circuit_traffic = gym.make("Overtake-v0", scenario="circuit_train")
    circuit_traffic.reset(seed=0)
    with pytest.raises(FileNotFoundError, match=r"ppo_circuit_traffic\.zip.*--algo ppo --circuit --traffic`"):
        agents.make("ppo", circuit_traffic)
    _untrained_traffic_model(tmp_path, "ppo", slots=3, name="ppo_traffic")
    agent = agents.make("ppo", traffic)
    assert agent.model_path == tmp_path / "ppo_traffic.zip"
    assert run_episode(traffic, agent, seed=0).outcome
    # a one-opponent model (no slots in its record) refuses a race with three, naming the fix
    plain = _untrained_model(tmp_path, "ppo", track_preview=0)
    with pytest.raises(ValueError, match=r"sees one opponent.*has 3.*--traffic"):
        run_episode(traffic, agents.make("ppo", traffic, model_path=str(plain)), seed=0)


def test_a_model_record_that_contradicts_the_model_is_refused(tmp_path):
    path = _untrained_traffic_model(tmp_path, "ppo", slots=4, name="ppo_traffic")
    path.with_suffix(".json").write_text(json.dumps({"track_preview": 0, "opponent_slots": 2}))
    env = gym.make("Overtake-v0", scenario="train")
    with pytest.raises(ValueError, match=r"opponent_slots=2 \(15 inputs\), but the model takes 27"):
        run_episode(env, agents.make("ppo", env, model_path=str(path)), seed=0)
    path.with_suffix(".json").write_text("{not json")
    with pytest.raises(ValueError, match="not readable JSON"):
        run_episode(env, agents.make("ppo", env, model_path=str(path)), seed=0)


@pytest.mark.parametrize("algo", [a for a in sb3.ALGOS if sb3.default_model_path(a, traffic=True).is_file()])
def test_shipped_traffic_model_is_documented_and_races_one_to_three_opponents(algo):
    path = sb3.default_model_path(algo, traffic=True)
    assert path.stat().st_size < 5e6 and "replay_buffer" not in zipfile.ZipFile(path).namelist()
    meta = json.loads(path.with_suffix(".json").read_text())
    assert (
        meta["algo"] == algo
        and meta["opponent_slots"] == 4
        and {"train", "mixed_traffic"} <= set(meta["scenario_mix"])
    )
    traffic = gym.make("Overtake-v0", scenario="train", max_episode_steps=300)
    agent = agents.make(algo, traffic)
    assert agent.model_path == path and agent.model.observation_space.shape == (27,)
    # against three it races to an outcome (it passes no train: the model card), picked by default
    assert all(run_episode(traffic, agent, seed).outcome for seed in range(2))
    # one opponent, through the slots: a broken slot mapping (a gap in the wrong slot, a flag lost)
    # leaves it blind to the car it must pass
    one = gym.make("Overtake-v0", scenario="passive")
    solo = agents.make(algo, one, model_path=str(path))
    assert [run_episode(one, solo, seed).outcome for seed in range(10)].count("overtaken") >= 6


def test_a_file_that_is_no_model_of_the_algorithm_fails_at_make(tmp_path):
    # 0.12.6: accepted at make, then SB3's own TypeError / "wasn't a zip-file" at the first act
    env = gym.make("Overtake-v0")
    with pytest.raises(ValueError, match="holds a SAC model; use agents.make\\('sac'"):
        agents.make("ppo", env, model_path=str(sb3.MODELS_DIR / "sac.zip"))
    with pytest.raises(ValueError, match="holds a PPO model"):
        agents.make("sac", env, model_path=str(sb3.MODELS_DIR / "ppo.zip"))
    text = tmp_path / "notes.zip"
    text.write_text("not a zip")
    with pytest.raises(ValueError, match="not a stable-baselines3 model"):
        agents.make("ppo", env, model_path=str(text))
    empty = tmp_path / "empty.zip"
    with zipfile.ZipFile(empty, "w") as archive:
        archive.writestr("readme.txt", "no model")
    with pytest.raises(ValueError, match="no data record or policy.pth"):
        agents.make("sac", env, model_path=str(empty))
    assert agents.make("ppo", env, model_path=str(sb3.MODELS_DIR / "ppo.zip")).model_path.name == "ppo.zip"


@pytest.mark.parametrize(
    "algo", [a for a in sb3.ALGOS if sb3.default_model_path(a, circuit=True, traffic=True).is_file()]
)
def test_shipped_circuit_traffic_model_is_documented_and_keeps_to_the_road(algo):
    path = sb3.default_model_path(algo, circuit=True, traffic=True)
    assert path.stat().st_size < 5e6 and "replay_buffer" not in zipfile.ZipFile(path).namelist()
    meta = json.loads(path.with_suffix(".json").read_text())
    assert meta["algo"] == algo and meta["opponent_slots"] == 4 and meta["track_preview"] == 12
    assert "circuit_train" in meta["scenario_mix"]
    env = gym.make("Overtake-v0", scenario="circuit_train", max_episode_steps=300)
    env.reset(seed=0)
    agent = agents.make(algo, env)
    assert agent.model_path == path and agent.model.observation_space.shape == (27 + 3 + 12,)
    outcomes = [run_episode(env, agent, seed).outcome for seed in range(12)]
    if algo == "ppo":
        # it passes no train (the model card) but follows on the road: a broken road or slot mapping
        # sends it off the road or into the cars in most episodes (measured: 11 of 12 on the road)
        assert outcomes.count("off_road") <= 3 and outcomes.count("timeout") >= 6, outcomes
    else:
        # SAC races through: it passes some trains (measured: 3 of these 12) and never follows, and
        # leaves the road in most of the rest (the model card); a broken mapping passes none
        assert outcomes.count("overtaken") >= 2 and outcomes.count("timeout") == 0, outcomes
