"""The output directory of a sweep: what was asked, what is done, and nothing lost in between.

* ``run.json`` — the run's parameters: agents (labels, names, options), families, episodes, seed
  and a fingerprint of the code that makes the records (env, agents, shipped models, rollout);
  a run is resumed only with the same ones (:func:`param_differences`). Also, not compared:
  how it ran (backend, workers, timeout) and when.
* ``episodes.jsonl`` — one record per line without its timing fields, appended and flushed by the
  parent as each episode ends (:class:`RunStore`); ``timings.jsonl`` — the timing fields
  (:data:`~experiments.benchmark.rollout.TIMING_FIELDS`) of each, keyed by agent, family, seed.
  A resumed run reads both back (a torn last line, from a killed process, is ignored) and runs
  only the missing episodes. At the end both are rewritten sorted by (agent, family, seed), so
  two runs of the same parameters give byte-identical ``episodes.jsonl`` (and ``episodes.csv``)
  while the timings, which always differ, stay apart (:func:`compare_runs`).

The checks before the first episode: ``--out`` must be a writable directory
(:func:`check_writable`), and one holding another run's outputs is never silently overwritten
(:func:`prepare`).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import tempfile
import time
import warnings
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import IO, Any

from experiments.benchmark.errors import SetupError
from experiments.benchmark.rollout import TIMING_FIELDS, EpisodeRecord
from experiments.benchmark.tasks import Key

RUN_FILE = "run.json"
EPISODES_JSONL = "episodes.jsonl"
TIMINGS_JSONL = "timings.jsonl"
PLOTS = ("rates.png", "step_time.png", "coverage.png", "calibration.png", "calibration_z.png")
OUTPUT_FILES = (
    RUN_FILE, EPISODES_JSONL, TIMINGS_JSONL, "episodes.csv", "timings.csv", "summary.md", "summary.json",
    "calibration.csv", "episodes.json", *PLOTS,
)  # fmt: skip
"""Every file a sweep writes (``episodes.json``: of earlier versions): what ``--overwrite`` removes."""
COMPARED = ("agents", "families", "episodes", "seed", "code")
"""The parameters that make the records: a run resumes only if they are the same."""
FORMAT = 1


def record_key(record: EpisodeRecord | Mapping[str, Any]) -> Key:
    data = record if isinstance(record, Mapping) else record.to_dict()
    return (str(data["agent"]), str(data["family"]), int(data["seed"]))


def sort_records(records: Iterable[EpisodeRecord]) -> list[EpisodeRecord]:
    return sorted(records, key=record_key)


# --- lines --------------------------------------------------------------------------------------
def episode_line(record: EpisodeRecord) -> str:
    return json.dumps(record.comparable(), default=repr) + "\n"


def timing_line(record: EpisodeRecord) -> str:
    data = record.to_dict()
    keys = {"agent": record.agent, "family": record.family, "seed": record.seed}
    return json.dumps({**keys, **{f: data[f] for f in TIMING_FIELDS}}, default=repr) + "\n"


def _read_jsonl(path: Path) -> list[dict[str, Any]]:
    if not path.is_file():
        return []
    lines = path.read_text().splitlines()
    out = []
    for i, line in enumerate(lines):
        if not line.strip():
            continue
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError:
            if i == len(lines) - 1:  # torn by a kill mid-write: that episode runs again
                warnings.warn(f"{path}: ignoring an incomplete last line", RuntimeWarning, stacklevel=2)
                continue
            raise SetupError(f"{path} line {i + 1} is not JSON: the file is damaged") from None
    return out


def read_records(out_dir: str | Path) -> list[EpisodeRecord]:
    """The records of ``out_dir`` (``episodes.jsonl`` with the timings of ``timings.jsonl``), sorted; the last line of an episode wins."""
    out = Path(out_dir)
    timings = {record_key(t): t for t in _read_jsonl(out / TIMINGS_JSONL)}
    records: dict[Key, EpisodeRecord] = {}
    for data in _read_jsonl(out / EPISODES_JSONL):
        key = record_key(data)
        timing = {k: v for k, v in timings.get(key, {}).items() if k in TIMING_FIELDS}
        records[key] = EpisodeRecord.from_dict({**data, **timing})
    return sort_records(records.values())


def _atomic_write(path: Path, text: str) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def write_journals(records: Sequence[EpisodeRecord], out_dir: str | Path) -> dict[str, Path]:
    """``episodes.jsonl`` and ``timings.jsonl`` of ``records``, sorted (replaced atomically)."""
    out = Path(out_dir)
    ordered = sort_records(records)
    _atomic_write(out / EPISODES_JSONL, "".join(episode_line(r) for r in ordered))
    _atomic_write(out / TIMINGS_JSONL, "".join(timing_line(r) for r in ordered))
    return {EPISODES_JSONL: out / EPISODES_JSONL, TIMINGS_JSONL: out / TIMINGS_JSONL}


# --- the directory ------------------------------------------------------------------------------
def check_writable(out: Path) -> None:
    """Raise :class:`SetupError` unless ``out`` is (or can be made) a writable directory."""
    if out.exists() and not out.is_dir():
        raise SetupError(f"--out {out} is a file, not a directory")
    try:
        out.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=out, prefix=".write-test-")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise SetupError(f"--out {out} is not a writable directory ({exc.strerror or exc})") from None


def existing_outputs(out: Path) -> list[str]:
    return [name for name in OUTPUT_FILES if (out / name).exists()]


def prepare(out: Path, resume: bool, overwrite: bool) -> RunStore:
    """Check ``out`` before the first episode (with ``overwrite``, :meth:`RunStore.clear` removes the
    old outputs once the run is about to start)."""
    check_writable(out)
    found = existing_outputs(out)
    if found and not resume and not overwrite:
        what = "a run" if RUN_FILE in found else "benchmark outputs"
        raise SetupError(
            f"--out {out} already holds {what} ({', '.join(found[:3])}{', ...' if len(found) > 3 else ''}); "
            "pass --resume to continue it or --overwrite to replace it"
        )
    elif found and resume and RUN_FILE not in found:
        raise SetupError(
            f"--out {out} has outputs but no {RUN_FILE}: it cannot be resumed (--overwrite replaces it)"
        )
    return RunStore(out)


def param_differences(
    old: Mapping[str, Any], new: Mapping[str, Any], ignore: Sequence[str] = ()
) -> list[str]:
    """How the record-making parameters of two runs differ (empty: the same run), leaving out the
    keys in ``ignore`` (``--report-only`` rewrites a run's outputs after the code changed)."""

    def show(key: str, value: Any) -> str:
        if key == "agents" and isinstance(value, list):
            return ", ".join(
                a.get("label", "?") + (json.dumps(a["options"], sort_keys=True) if a.get("options") else "")
                for a in value
            )
        if key == "families" and isinstance(value, list):
            return ",".join(map(str, value))
        return json.dumps(value)

    out = []
    for key in COMPARED:
        if key not in ignore and old.get(key) != new.get(key):
            if key == "code":
                out.append(
                    "code: the env/agents code or the models changed since the run started "
                    f"(fingerprint {old.get(key)} in {RUN_FILE}, {new.get(key)} now)"
                )
            else:
                out.append(f"{key}: {show(key, old.get(key))} in {RUN_FILE}, {show(key, new.get(key))} now")
    return out


def code_fingerprint() -> str:
    """A hash of what makes a record: the env, the agents (with the shipped models) and the rollout."""
    import agents
    import gp_overtake_env
    from experiments.benchmark import families, rollout

    files: list[Path] = []
    for package in (gp_overtake_env, agents):
        root = Path(package.__file__ or "").parent
        files += [p for p in root.rglob("*") if p.is_file() and "__pycache__" not in p.parts]
    files += [Path(m.__file__ or "") for m in (families, rollout)]
    digest = hashlib.sha256()
    for path in sorted(files):
        if path.suffix in (".pyc", ".pyo"):
            continue
        digest.update(path.name.encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


class RunStore:
    """``run.json`` and the two journals of one output directory (see the module doc)."""

    def __init__(self, out: Path) -> None:
        self.out = Path(out)
        self._files: list[IO[str]] = []

    @property
    def run_file(self) -> Path:
        return self.out / RUN_FILE

    def read_params(self) -> dict[str, Any] | None:
        if not self.run_file.is_file():
            return None
        try:
            data = json.loads(self.run_file.read_text())
        except json.JSONDecodeError:
            raise SetupError(f"{self.run_file} is not JSON: the file is damaged") from None
        return data if isinstance(data, dict) else None

    def write_params(self, params: Mapping[str, Any], runtime: Mapping[str, Any]) -> None:
        old = self.read_params() or {}
        history = list(old.get("history", []))
        history.append({"started": time.strftime("%Y-%m-%d %H:%M:%S"), **runtime})
        payload = {"format": FORMAT, **{k: params[k] for k in COMPARED}, "history": history}
        _atomic_write(self.run_file, json.dumps(payload, indent=1, default=repr) + "\n")

    def clear(self) -> None:
        """Remove every output of an earlier run (:data:`OUTPUT_FILES`); other files stay."""
        for name in existing_outputs(self.out):
            (self.out / name).unlink()

    def load(self) -> list[EpisodeRecord]:
        return read_records(self.out)

    def open(self) -> None:
        self._files = [(self.out / EPISODES_JSONL).open("a"), (self.out / TIMINGS_JSONL).open("a")]

    def append(self, record: EpisodeRecord) -> None:
        """Append ``record`` to the journals and flush them (it survives a kill of this process)."""
        episodes, timings = self._files
        timings.write(timing_line(record))  # first: an episode line without its timing only lacks timings
        timings.flush()
        episodes.write(episode_line(record))
        episodes.flush()

    def close(self) -> None:
        for fh in self._files:
            fh.close()
        self._files = []


def compare_runs(a: str | Path, b: str | Path) -> tuple[bool, list[str]]:
    """Whether two output directories hold the same results, timings aside; and what differs."""
    a, b = Path(a), Path(b)
    for d in (a, b):
        if not (d / EPISODES_JSONL).is_file():
            raise SetupError(f"{d} has no {EPISODES_JSONL}: not a benchmark output directory")
    ra = {record_key(r): r.comparable() for r in read_records(a)}
    rb = {record_key(r): r.comparable() for r in read_records(b)}
    lines = []
    only_a, only_b = sorted(set(ra) - set(rb)), sorted(set(rb) - set(ra))
    if only_a:
        lines.append(f"{len(only_a)} episodes only in {a}, e.g. {only_a[0]}")
    if only_b:
        lines.append(f"{len(only_b)} episodes only in {b}, e.g. {only_b[0]}")
    differ = [k for k in sorted(set(ra) & set(rb)) if ra[k] != rb[k]]
    for key in differ[:5]:
        fields = [f for f in ra[key] if ra[key][f] != rb[key].get(f)]
        lines.append(f"{key}: {', '.join(f'{f} {ra[key][f]!r} vs {rb[key].get(f)!r}' for f in fields)}")
    if len(differ) > 5:
        lines.append(f"... {len(differ)} episodes differ in all")
    same = not (only_a or only_b or differ)
    if same:
        lines.append(f"identical results: {len(ra)} episodes (timings aside)")
        for name in (EPISODES_JSONL, "episodes.csv"):
            fa, fb = a / name, b / name
            if fa.is_file() and fb.is_file():
                state = (
                    "byte-identical" if fa.read_bytes() == fb.read_bytes() else "same records, bytes differ"
                )
                lines.append(f"{name}: {state}")
    return same, lines
