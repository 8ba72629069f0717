"""``gp-overtake compare``: two runs of the same episodes, paired per agent."""

from __future__ import annotations

import pytest

from experiments.benchmark.compare import compare_runs, comparison_markdown, comparison_text, main
from experiments.benchmark.rollout import EpisodeRecord
from experiments.benchmark.store import write_journals


def _record(seed: int, outcome: str, steps: int = 40, agent: str = "gp_smpc", tto: float | None = None):
    return EpisodeRecord(
        agent=agent, family="train", seed=seed, outcome=outcome, steps=steps,
        time_to_overtake=tto if tto is not None else (8.0 if outcome == "overtaken" else None),
    )  # fmt: skip


def _runs() -> tuple[list[EpisodeRecord], list[EpisodeRecord]]:
    base = [_record(s, "overtaken") for s in range(10)] + [_record(10, "collision"), _record(11, "collision")]
    cand = [_record(s, "overtaken") for s in range(9)] + [_record(9, "off_road")]
    cand += [_record(10, "overtaken", tto=9.0), _record(11, "timeout", steps=300), _record(12, "overtaken")]
    cand[3] = _record(3, "overtaken", steps=41)  # the same outcome, one step later: not "alike"
    return base, cand


def test_the_pairs_count_what_changed_and_test_it():
    base, cand = _runs()
    (c,) = compare_runs(base, cand)
    assert c.n == 12, "seed 12 ran in the candidate only: no pair"
    assert c.base["overtaken"] == 10 and c.base["collision"] == 2
    assert c.candidate["overtaken"] == 10 and c.candidate["off_road"] == 1 and c.candidate["timeout"] == 1
    assert c.alike == 12 - 1 - 3
    assert set(c.changed) == {
        ("train", 9, "overtaken", "off_road"),
        ("train", 10, "collision", "overtaken"),
        ("train", 11, "collision", "timeout"),
    }
    # safe: the candidate made 10 and 11 safe and broke 9; overtaken: won 10, lost 9
    assert (c.safe.wins, c.safe.losses, c.safe.ties) == (2, 1, 9)
    assert (c.overtaken.wins, c.overtaken.losses) == (1, 1)
    assert c.tto == pytest.approx((8.0, 8.0))  # over the 9 pairs both overtook
    text = comparison_text([c])
    assert "10 / 2 / 0 / 0 -> 10 / 0 / 1 / 1" in text and "train 9: overtaken -> off_road" in text
    assert "| `gp_smpc` | 12 |" in comparison_markdown([c])


def test_runs_that_cannot_be_paired_are_an_error(tmp_path, capsys):
    base, cand = _runs()
    with pytest.raises(ValueError, match=r"no agent in common \(base: \['gp_smpc'\], candidate: \['mpc'\]\)"):
        compare_runs(base, [_record(0, "overtaken", agent="mpc")])
    with pytest.raises(ValueError, match=r"agents \['mpc'\] are not in the runs"):
        compare_runs(base, cand, agents=["mpc"])
    with pytest.raises(ValueError, match="no episode"):
        compare_runs(base, [_record(99, "overtaken")])
    for name, records in (("base", base), ("cand", cand)):
        (tmp_path / name).mkdir()
        write_journals(records, tmp_path / name)
    assert main([str(tmp_path / "base"), str(tmp_path / "cand"), "--markdown"]) == 0
    assert "| `gp_smpc` | 12 |" in capsys.readouterr().out
    with pytest.raises(SystemExit) as exit_info:
        main([str(tmp_path / "base"), str(tmp_path / "missing")])
    assert exit_info.value.code == 2
    with pytest.raises(SystemExit):
        main([str(tmp_path / "base"), str(tmp_path / "cand"), "--agents", "sac"])


def test_versus_pairs_the_agents_of_one_run():
    base, cand = _runs()
    one_run = base + [
        EpisodeRecord(
            agent="mpc", family=r.family, seed=r.seed, outcome=r.outcome, steps=r.steps, time_to_overtake=r.time_to_overtake
        )
        for r in cand
    ]  # fmt: skip
    (c,) = compare_runs(one_run, one_run, agents=["mpc"], versus="gp_smpc")
    assert c.agent == "mpc vs gp_smpc" and c.n == 12
    assert (c.safe.wins, c.safe.losses) == (2, 1), "the same pairs as the two runs above"
    with pytest.raises(ValueError, match="not in the runs"):
        compare_runs(one_run, one_run, versus="sac")
