"""Rendering is an optional extra: the env runs without pygame and highway-env."""

from __future__ import annotations

import re
import subprocess
import sys
import textwrap

import gymnasium as gym
import numpy as np
import pytest

import gp_overtake_env  # noqa: F401  (registers Overtake-v0)
from gp_overtake_env.overlay import Overlay

HINT = "pip install 'gp-overtake[render]'"
_RENDERING = "gp_overtake_env.rendering"
_EXTRA = ("pygame", "highway_env")


def _is_rendering(name: str) -> bool:
    return name == _RENDERING or name.startswith(_RENDERING + ".")


@pytest.fixture
def no_render_extra(monkeypatch):
    """pygame and highway-env "not installed" (``None`` in ``sys.modules``), renderer modules uncached."""
    for name in [n for n in sys.modules if n.split(".")[0] in _EXTRA] + list(_EXTRA):
        monkeypatch.setitem(sys.modules, name, None)
    cached = {n: m for n, m in sys.modules.items() if _is_rendering(n)}
    for name in cached:
        del sys.modules[name]
    yield
    for name in [n for n in sys.modules if _is_rendering(n)]:
        del sys.modules[name]  # half-imported copies from the failed import
    sys.modules.update(cached)


def test_env_constructs_resets_and_steps_without_the_render_extra(no_render_extra):
    env = gym.make("Overtake-v0", scenario="random")
    obs, info = env.reset(seed=0)
    env.unwrapped.set_overlay(Overlay(ev_plan=np.zeros((3, 2)), label="x"))  # no renderer needed
    for _ in range(5):
        obs, reward, terminated, truncated, info = env.step(np.array([0.0, 0.0]))
    assert obs.shape == (8,) and np.isfinite(reward)
    with pytest.warns(UserWarning, match="render_mode"):
        assert env.render() is None  # no render_mode: a warning, nothing imported
    env.close()
    assert not any(_is_rendering(n) for n in sys.modules)


def test_importing_the_renderer_without_the_extra_names_the_pip_command(no_render_extra):
    with pytest.raises(ImportError, match=re.escape(HINT)):
        import gp_overtake_env.rendering  # noqa: F401


def test_rendering_without_the_extra_raises_the_pip_command_at_render(no_render_extra):
    env = gym.make("Overtake-v0", render_mode="rgb_array")
    env.reset(seed=0)  # rgb_array draws nothing at reset
    env.step(np.array([0.0, 0.0]))
    with pytest.raises(ImportError) as exc:
        env.render()
    assert HINT in str(exc.value)
    env.close()


def test_a_fresh_interpreter_never_imports_pygame_or_highway_env():
    """Stronger than the monkeypatch: nothing on the env's path imports the render extra."""
    code = textwrap.dedent(
        """
        import sys
        import gymnasium as gym
        import numpy as np
        import gp_overtake_env
        from gp_overtake_env import docs, wrappers
        from gp_overtake_env.overlay import Overlay
        env = wrappers.make_rl_env("weaver")
        env.reset(seed=0)
        env.unwrapped.set_overlay(Overlay(tv_mean=np.zeros((2, 2))))
        for _ in range(3):
            env.step(np.zeros(2))
        docs.config_table()
        loaded = sorted(n for n in sys.modules if n.split(".")[0] in ("pygame", "highway_env"))
        assert not loaded, loaded
        assert not any(n.startswith("gp_overtake_env.rendering") for n in sys.modules)
        """
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)
