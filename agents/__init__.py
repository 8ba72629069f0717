"""agents: controllers for ``Overtake-v0`` behind one interface (see :mod:`agents.base`).

``agents.make(name, env, **options)`` with a name from ``agents.AGENTS``.
"""

from agents.base import AGENTS, Agent, agent_class, make, register

register("gp_smpc", "agents.smpc_agent:GPSMPCAgent")
register("mpc", "agents.smpc_agent:MPCAgent")
register("smpc_fixed", "agents.smpc_agent:FixedSMPCAgent")
register("rule", "agents.rule:RuleAgent")
register("idle", "agents.rule:IdleAgent")
register("ppo", "agents.rl:PPOAgent")
register("sac", "agents.rl:SACAgent")

__all__ = ["AGENTS", "Agent", "agent_class", "make", "register"]
