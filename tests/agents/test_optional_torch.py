"""torch is the ``gp`` extra: the env and the non-GP agents run without it; GP-SMPC says how to get it."""

from __future__ import annotations

import subprocess
import sys
import textwrap

BLOCK_TORCH = """
import importlib.abc, sys
class _NoTorch(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path, target=None):
        if name == "torch" or name.startswith("torch."):
            raise ImportError(f"No module named {name!r} (blocked by the test)")
        return None
sys.meta_path.insert(0, _NoTorch())
"""


def _run(code: str) -> subprocess.CompletedProcess[str]:
    script = BLOCK_TORCH + textwrap.dedent(code)
    return subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)


def test_env_and_mpc_run_without_torch_and_gp_smpc_names_the_extra():
    result = _run(
        """
        import gymnasium as gym
        import gp_overtake_env, agents
        env = gym.make("Overtake-v0", scenario="paper")
        for name in ("mpc", "smpc_fixed", "rule"):
            assert agents.run_episode(env, agents.make(name, env), seed=0).outcome == "overtaken", name
        assert "torch" not in sys.modules
        try:
            agents.make("gp_smpc", env)
        except ImportError as exc:
            print("HINT:", exc)
        else:
            raise SystemExit("gp_smpc built without torch")
        """
    )
    assert result.returncode == 0, result.stderr
    assert "pip install 'gp-overtake[gp]'" in result.stdout
