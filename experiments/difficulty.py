"""Difficulty as a dial: success and safety over the EV's speed advantage and the TV's lateral authority.

    gp-overtake difficulty --episodes 50 --workers 2 --out outputs/difficulty --readme README.md
    gp-overtake difficulty --dv 2,6,10 --uy 0.4,1.6 --episodes 5 --workers 1     # a quick look
    python -m experiments.difficulty --opponents blocking,multi_blocker ...

A **cell** is an opponent family (default ``blocking``, the paper blocker on random starts) with

* the **speed advantage** ``Δv`` (``--dv``, default 2, 4, 6, 8, 10 m/s): the TV drives at
  ``ev_v_ref − Δv`` (its reference speed is its start speed). The blocking preset draws the TV's
  speed inside ``tv_init`` (``U(40, 54)`` against ``ev_v_ref = 60``: Δv from 6 to 20), so a config
  override could only fix the whole start; the cell uses the preset's parameter
  ``blocking[speed_advantage=Δv]`` (:func:`gp_overtake_env.scenarios.with_speed_advantage`), which
  keeps every other draw (gap, lateral offsets, the EV's start speed ``U(55, 65)``, which it
  then regulates to ``ev_v_ref``);
* the **lateral authority** ``|u_y|max`` (``--uy``, default 0.4, 0.8, 1.2, 1.6 m/s²): the TV's
  input bounds ``tv_u_min[1] = −|u_y|max``, ``tv_u_max[1] = |u_y|max`` (a config override; the
  paper's is 0.4);
* every cell of an opponent uses that opponent's episode seeds (``Family.seeds_from``): episode
  ``i`` starts alike in every cell but for the dial — common random numbers along the sweep;
* the step limit grows at small Δv so that the farthest start (gap 110 m) can be reached and
  passed: ``max(150, ⌈((110 + l_veh) / Δv + 20 s) / dt⌉)`` steps (150 = the registered 30 s;
  Δv = 2: 388 steps) — otherwise a low speed advantage would only measure the time limit.

Agents (default ``gp_smpc, smpc_fixed, mpc, rule``; entries such as ``gp_smpc:hard`` work) run on
the same episodes of every cell, through the benchmark's runner and journal
(:func:`experiments.benchmark.study.run_study`; ``--resume`` continues a run). Per cell and
agent: success, collision, near-miss and planned-violation rates with 95 % intervals, and the
first agent **paired** against each other one on the same seeds (wins/losses/ties of success,
exact McNemar p-value, :mod:`experiments.benchmark.paired`). Outputs in ``--out``: the
benchmark's files, ``difficulty.md`` / ``difficulty.csv`` / ``paired.csv`` and a figure per
metric (``difficulty_<metric>.png``: x = Δv, a panel per opponent × |u_y|max, a line per agent);
``--readme README.md`` writes the table into README's ``difficulty`` region.

Exit status: 0 done; 1 some episodes errored; 2 bad flags or an unusable ``--out``; 130 interrupted.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass

from experiments.benchmark.cli import csv_list, select_entries
from experiments.benchmark.entries import AgentEntryError
from experiments.benchmark.errors import SetupError
from experiments.benchmark.families import FAMILIES, Family, get_family
from experiments.benchmark.report import write_report
from experiments.benchmark.runner import agent_labels
from experiments.benchmark.study import (
    RunOptions,
    add_run_flags,
    check_run_flags,
    finish_study,
    run_code,
    run_study,
)
from experiments.headless import headless_defaults
from gp_overtake_env.config import OvertakeConfig
from gp_overtake_env.scenarios import get_scenario

DEFAULT_SPEED_ADVANTAGES = (2.0, 4.0, 6.0, 8.0, 10.0)
DEFAULT_LATERAL_LIMITS = (0.4, 0.8, 1.2, 1.6)
DEFAULT_OPPONENTS = ("blocking",)
DEFAULT_AGENTS = ("gp_smpc", "smpc_fixed", "mpc", "rule")
DEFAULT_EPISODES = 50
GAP_MAX = 110.0
"""[m] The largest initial gap the random presets draw (:func:`gp_overtake_env.scenarios.random_start`)."""
MANOEUVRE_S = 20.0
"""[s] Time allowed on top of closing the largest gap at Δv (lateral manoeuvre, braking)."""
REGION = "difficulty"
_DEFAULTS = OvertakeConfig()


def step_limit(
    speed_advantage: float, dt: float = _DEFAULTS.dt, veh_length: float = _DEFAULTS.veh_length
) -> int:
    """The cell's step limit: the registered 150, or enough to close ``GAP_MAX + l_veh`` at ``Δv`` plus :data:`MANOEUVRE_S`."""
    if not speed_advantage > 0:
        raise ValueError(f"the speed advantage must be > 0 m/s, got {speed_advantage}")
    return max(150, math.ceil(((GAP_MAX + veh_length) / speed_advantage + MANOEUVRE_S) / dt))


@dataclass(frozen=True)
class Cell:
    """One point of the sweep: an opponent family at a speed advantage and a lateral authority."""

    opponent: str
    speed_advantage: float
    """Δv [m/s]: ``ev_v_ref`` minus the TV's speed."""
    lateral_limit: float
    """``|u_y|max`` [m/s²] of the TV."""

    @property
    def name(self) -> str:
        """The cell's family name, e.g. ``blocking_dv4_uy0.8``."""
        return f"{self.opponent}_dv{self.speed_advantage:g}_uy{self.lateral_limit:g}"

    def family(self) -> Family:
        """The cell as a benchmark family (see the module doc)."""
        base = get_family(self.opponent)
        u_min, u_max = _longitudinal_bounds(base)
        return Family(
            name=self.name,
            scenario=f"{base.scenario}[speed_advantage={self.speed_advantage:g}]",
            config={
                **base.config,
                "tv_u_min": (u_min, -self.lateral_limit),
                "tv_u_max": (u_max, self.lateral_limit),
            },
            description=f"{base.name} with Δv = {self.speed_advantage:g} m/s, |u_y|max = {self.lateral_limit:g} m/s²",
            seeds_from=base.seeds_from or base.name,
            max_episode_steps=step_limit(self.speed_advantage),
        )


def _longitudinal_bounds(family: Family) -> tuple[float, float]:
    """The family's TV ``ux`` bounds (its preset's and overrides', else the default), kept as they are."""
    config = OvertakeConfig.from_dict({**get_scenario(family.scenario).overrides, **family.config})
    return float(config.tv_u_min[0]), float(config.tv_u_max[0])


def make_cells(
    opponents: Sequence[str], speed_advantages: Sequence[float], lateral_limits: Sequence[float]
) -> list[Cell]:
    """Every (opponent, Δv, |u_y|max), in that order; ValueError for a bad value or opponent."""
    for opponent in opponents:
        family = get_family(opponent)
        if family.deterministic:
            raise ValueError(
                f"opponent family {opponent!r} is deterministic: the sweep needs a randomised one"
            )
    for dv in speed_advantages:
        step_limit(dv)
        if dv >= _DEFAULTS.ev_v_ref:
            raise ValueError(
                f"a speed advantage of {dv:g} m/s leaves the TV no speed (ev_v_ref {_DEFAULTS.ev_v_ref:g})"
            )
    for uy in lateral_limits:
        if not uy > 0:
            raise ValueError(f"|u_y|max must be > 0 m/s², got {uy}")
    return [
        Cell(o, float(dv), float(uy)) for o in opponents for dv in speed_advantages for uy in lateral_limits
    ]


def _floats(text: str) -> list[float]:
    try:
        return [float(s) for s in text.split(",") if s.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a comma-separated list of numbers: {text!r}") from None


def build_parser(prog: str | None = None) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog=prog or "gp-overtake difficulty",
        description="Sweep the speed advantage and the TV's lateral authority; paired agent comparisons.",
        epilog=(__doc__ or "").split("\n\n", 2)[2],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--dv", type=_floats, default=list(DEFAULT_SPEED_ADVANTAGES),
                   help="speed advantages Δv [m/s] (default 2,4,6,8,10)")  # fmt: skip
    p.add_argument("--uy", type=_floats, default=list(DEFAULT_LATERAL_LIMITS),
                   help="TV lateral input limits |u_y|max [m/s²] (default 0.4,0.8,1.2,1.6)")  # fmt: skip
    p.add_argument("--opponents", type=csv_list, default=list(DEFAULT_OPPONENTS),
                   help="opponent families (default blocking; e.g. blocking,multi_blocker)")  # fmt: skip
    p.add_argument("--agents", type=csv_list, default=list(DEFAULT_AGENTS),
                   help=f"agents, NAME or NAME:VARIANT; the first is paired against the others "
                   f"(default {','.join(DEFAULT_AGENTS)})")  # fmt: skip
    add_run_flags(p, "outputs/difficulty", DEFAULT_EPISODES, 0)
    return p


def parse_args(
    argv: Sequence[str] | None = None, prog: str | None = None
) -> tuple[argparse.Namespace, list[Cell]]:
    p = build_parser(prog)
    args = p.parse_args(argv)
    check_run_flags(p, args, REGION)
    if not (args.dv and args.uy and args.opponents and args.agents):
        p.error("--dv, --uy, --opponents and --agents must name at least one each")
    unknown = [f for f in args.opponents if f not in FAMILIES]
    if unknown:
        p.error(f"unknown opponent family {', '.join(unknown)}; valid families are: {', '.join(FAMILIES)}")
    try:
        cells = make_cells(args.opponents, args.dv, args.uy)
    except ValueError as exc:
        p.error(str(exc))
    names = [c.name for c in cells]
    if len(set(names)) != len(names):
        p.error("--dv, --uy or --opponents list a value twice")
    return args, cells


def main(argv: Sequence[str] | None = None, prog: str | None = None) -> int:
    """``gp-overtake difficulty``; the exit status (see the module doc)."""
    from experiments.difficulty_report import region_text, write_outputs

    args, cells = parse_args(argv, prog)
    name = prog or "gp-overtake difficulty"
    headless_defaults()
    families = [c.family() for c in cells]
    try:
        entries = select_entries(args)  # names and --agent-options checked
        records, wall = run_study(entries, families, RunOptions.from_args(args), name)
    except (SetupError, AgentEntryError) as exc:
        print(f"{name}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    labels = agent_labels(entries)
    meta = {
        "agents": ",".join(labels), "opponents": ",".join(args.opponents), "dv": ",".join(f"{v:g}" for v in args.dv),
        "uy": ",".join(f"{v:g}" for v in args.uy), "episodes": args.episodes, "seed": args.seed,
        "code": run_code(args.out),
        **({} if args.report_only else {"wall_s": round(wall, 1)}),
    }  # fmt: skip
    write_report(
        records, args.out, meta=meta, plots=not args.no_plots, agents=labels, families=[c.name for c in cells]
    )
    table = write_outputs(records, cells, labels, args.out, meta, plots=not args.no_plots)
    print("\n" + table + "\n")
    return finish_study(
        name, args.readme, REGION, lambda: region_text(records, cells, labels, meta), records, wall,
        args.out / 'difficulty.md', args.out / "summary.md",
    )  # fmt: skip


if __name__ == "__main__":
    sys.exit(main())
