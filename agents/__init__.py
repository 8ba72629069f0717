"""agents: controllers for ``Overtake-v0`` behind one interface (see :mod:`agents.base`).

``agents.make(name, env, **options)`` with a name from ``agents.AGENTS``; one episode with
:func:`run_episode`.
"""

from agents.base import (
    AGENTS,
    Agent,
    AgentError,
    AgentOptionError,
    Diagnostics,
    UnknownAgentError,
    agent_class,
    make,
    register,
)
from agents.episode import Episode, run_episode
from agents.spec import ControllerSpec
from agents.threads import limit_threads

register("gp_smpc", "agents.smpc.agent:GPSMPCAgent")
register("mpc", "agents.smpc.agent:MPCAgent")
register("smpc_fixed", "agents.smpc.agent:FixedSMPCAgent")
register("rule", "agents.rule:RuleAgent")
register("idle", "agents.rule:IdleAgent")
register("ppo", "agents.sb3:PPOAgent")
register("sac", "agents.sb3:SACAgent")

__all__ = [
    "AGENTS",
    "Agent",
    "AgentError",
    "AgentOptionError",
    "ControllerSpec",
    "Diagnostics",
    "Episode",
    "UnknownAgentError",
    "agent_class",
    "limit_threads",
    "make",
    "register",
    "run_episode",
]
