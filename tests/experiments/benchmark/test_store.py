"""The output directory (:mod:`experiments.benchmark.store`): checks, journals, parameters, comparison."""

from __future__ import annotations

import json

import pytest

from experiments.benchmark.errors import SetupError
from experiments.benchmark.rollout import TIMING_FIELDS, EpisodeRecord
from experiments.benchmark.store import (
    EPISODES_JSONL,
    OUTPUT_FILES,
    TIMINGS_JSONL,
    RunStore,
    check_writable,
    code_fingerprint,
    compare_runs,
    param_differences,
    prepare,
    read_records,
    write_journals,
)


def _rec(seed, outcome="overtaken", **kw):
    return EpisodeRecord(
        agent="rule", family="blocking", seed=seed, outcome=outcome, steps=10, act_ms_median=0.1 * seed, **kw
    )


def test_out_must_be_a_writable_directory(tmp_path):
    afile = tmp_path / "file"
    afile.write_text("x")
    with pytest.raises(SetupError, match="is a file, not a directory"):
        check_writable(afile)
    with pytest.raises(SetupError, match="not a writable directory"):
        check_writable(afile / "below")
    check_writable(tmp_path / "new" / "dir")
    assert (tmp_path / "new" / "dir").is_dir() and not list((tmp_path / "new" / "dir").iterdir())


def test_another_run_is_never_silently_overwritten(tmp_path):
    out = tmp_path / "out"
    store = prepare(out, resume=False, overwrite=False)  # a new directory: fine
    store.write_params({"agents": [], "families": [], "episodes": 1, "seed": 0, "code": "x"}, {})
    for name in ("episodes.csv", "rates.png", "episodes.json"):
        (out / name).write_text("old")
    (out / "notes.txt").write_text("mine")
    with pytest.raises(SetupError, match="already holds a run .*--resume.*--overwrite"):
        prepare(out, resume=False, overwrite=False)
    prepare(out, resume=True, overwrite=False)  # resuming is allowed
    prepare(out, resume=False, overwrite=True).clear()
    assert not any((out / name).exists() for name in OUTPUT_FILES), "no stale output survives"
    assert (out / "notes.txt").read_text() == "mine", "files that are not outputs stay"
    (out / "summary.md").write_text("old")
    with pytest.raises(SetupError, match="no run.json: it cannot be resumed"):
        prepare(out, resume=True, overwrite=False)


def test_journal_lines_are_flushed_per_record_and_read_back(tmp_path):
    store = RunStore(tmp_path)
    store.open()
    try:
        store.append(_rec(2))
        lines = (tmp_path / EPISODES_JSONL).read_text().splitlines()  # while the file is still open
        assert len(lines) == 1 and json.loads(lines[0])["seed"] == 2
        assert not set(TIMING_FIELDS) & set(json.loads(lines[0])), "no timing in the results"
        assert json.loads((tmp_path / TIMINGS_JSONL).read_text())["act_ms_median"] == pytest.approx(0.2)
        store.append(_rec(1, "collision"))
        store.append(_rec(2, "timeout"))  # the same episode again (a retried error): the last one wins
    finally:
        store.close()
    back = read_records(tmp_path)
    assert [(r.seed, r.outcome, r.act_ms_median) for r in back] == [
        (1, "collision", 0.1),
        (2, "timeout", 0.2),
    ]


def test_a_torn_last_line_is_ignored_a_damaged_file_is_an_error(tmp_path):
    write_journals([_rec(1), _rec(2)], tmp_path)
    with (tmp_path / EPISODES_JSONL).open("a") as fh:
        fh.write('{"agent": "rule", "fam')  # the parent was killed mid-write
    with pytest.warns(RuntimeWarning, match="incomplete last line"):
        assert [r.seed for r in read_records(tmp_path)] == [1, 2]
    (tmp_path / EPISODES_JSONL).write_text("garbage\n" + (tmp_path / TIMINGS_JSONL).read_text())
    with pytest.raises(SetupError, match="line 1 is not JSON"):
        read_records(tmp_path)


def test_parameter_differences_are_named():
    old = {
        "agents": [{"label": "rule", "name": "rule", "options": {}}], "families": ["paper"], "episodes": 2,
        "seed": 0, "code": "abc",
    }  # fmt: skip
    assert param_differences(old, dict(old)) == []
    new = {**old, "episodes": 3, "agents": [{"label": "rule", "name": "rule", "options": {"clearance": 1.2}}]}
    diffs = param_differences(old, new)
    assert diffs == ['agents: rule in run.json, rule{"clearance": 1.2} now', "episodes: 2 in run.json, 3 now"]
    assert "models changed since the run started" in param_differences(old, {**old, "code": "def"})[0]
    assert param_differences(old, {**new, "code": "def"}, ignore=("code",)) == diffs, "all but the code"
    assert code_fingerprint() == code_fingerprint() and len(code_fingerprint()) == 16


def test_compare_runs_timings_aside(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir(), b.mkdir()
    write_journals([_rec(1), _rec(2)], a)
    write_journals([_rec(2), EpisodeRecord(**{**_rec(1).to_dict(), "wall_s": 9.0})], b)
    same, lines = compare_runs(a, b)
    assert same and "episodes.jsonl: byte-identical" in lines
    write_journals([_rec(1), _rec(2, "collision")], b)
    same, lines = compare_runs(a, b)
    assert not same and "outcome 'overtaken' vs 'collision'" in lines[0]
    write_journals([_rec(1)], b)
    assert compare_runs(a, b) == (False, [f"1 episodes only in {a}, e.g. ('rule', 'blocking', 2)"])
    with pytest.raises(SetupError, match="not a benchmark output directory"):
        compare_runs(a, tmp_path / "nothing")
