"""Markdown tables generated from the code, so that the README cannot drift from it.

Each table has one source of truth:

* :func:`scenario_table` — :data:`gp_overtake_env.scenarios.SCENARIOS` and each preset's
  ``description``;
* :func:`behavior_table` — :data:`gp_overtake_env.opponents.BEHAVIORS` and each class's
  docstring;
* :func:`reward_table` — the fields of :class:`~gp_overtake_env.config.RewardWeights`, their
  docstrings (the term's value) and defaults (the weights);
* :func:`config_table` — the fields of :class:`~gp_overtake_env.config.OvertakeConfig`, their
  defaults and docstrings.

A field's (or class's) documentation is the first paragraph of its docstring; RST
``literals`` and cross-references become Markdown code spans.

The README holds each table between ``<!-- BEGIN generated:NAME -->`` and
``<!-- END generated:NAME -->`` (``tests/test_readme_tables.py`` checks that they are current)::

    python -m gp_overtake_env.docs                     # print every table
    python -m gp_overtake_env.docs reward config       # print some
    python -m gp_overtake_env.docs --write README.md   # rewrite the marked regions in place
    python -m gp_overtake_env.docs --check README.md   # exit 1 if a region is out of date
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import inspect
import re
import sys
import textwrap
from collections.abc import Callable, Sequence
from pathlib import Path

from gp_overtake_env.config import OvertakeConfig, RewardWeights
from gp_overtake_env.opponents import BEHAVIORS
from gp_overtake_env.scenarios import SCENARIOS

__all__ = [
    "TABLES",
    "behavior_table",
    "config_table",
    "field_docs",
    "region",
    "reward_table",
    "scenario_table",
    "update_regions",
]

REGEN_COMMAND = "python -m gp_overtake_env.docs --write README.md"


# --- text helpers ----------------------------------------------------------------------
def summary(doc: str) -> str:
    """The first paragraph of a docstring, on one line."""
    first = inspect.cleandoc(doc).split("\n\n", 1)[0]
    return " ".join(line.strip() for line in first.splitlines())


_ROLE = re.compile(r":[\w:]+:`(~?)([^`<]+?)\s*(?:<[^`>]*>)?`")
"""An RST cross-reference such as ``:data:`~pkg.mod.NAME```."""


def _role_text(match: re.Match[str]) -> str:
    target = match.group(2)
    return f"`{target.rsplit('.', 1)[-1] if match.group(1) else target}`"


def _cell(text: str) -> str:
    """Docstring text as a Markdown table cell: RST literals and references to code spans, pipes
    escaped, no final full stop."""
    text = _ROLE.sub(_role_text, text).replace("``", "`").replace("|", "\\|")
    return text[:-1] if text.endswith(".") else text


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines)


def _literal(value: object) -> str:
    """A default as it would be written in a config: floats compact inside tuples."""
    if isinstance(value, tuple):
        return "(" + ", ".join(_literal_item(v) for v in value) + ")"
    if isinstance(value, str):
        return f'"{value}"'
    if dataclasses.is_dataclass(value):
        return f"{type(value).__name__}()"
    return repr(value)


def _literal_item(value: object) -> str:
    if isinstance(value, float):
        return f"{value:g}"
    return _literal(value)


def field_docs(cls: type) -> dict[str, str]:
    """The first paragraph of each field's docstring (the string literal right after it).

    Read from the class's source; a dataclass field without a docstring raises ``ValueError``
    (every documented table needs one).
    """
    tree = ast.parse(textwrap.dedent(inspect.getsource(cls)))
    body = tree.body[0].body if tree.body and isinstance(tree.body[0], ast.ClassDef) else []
    docs: dict[str, str] = {}
    for stmt, nxt in zip(body, [*body[1:], None], strict=True):
        if (
            isinstance(stmt, ast.AnnAssign)
            and isinstance(stmt.target, ast.Name)
            and isinstance(nxt, ast.Expr)
            and isinstance(nxt.value, ast.Constant)
            and isinstance(nxt.value.value, str)
        ):
            docs[stmt.target.id] = summary(nxt.value.value)
    if dataclasses.is_dataclass(cls):
        missing = [f.name for f in dataclasses.fields(cls) if f.name not in docs]
        if missing:
            raise ValueError(f"{cls.__name__} fields without a docstring: {', '.join(missing)}")
    return docs


def _default(f: dataclasses.Field[object]) -> object:
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    raise ValueError(f"field {f.name!r} has no default")


# --- the tables ------------------------------------------------------------------------
def scenario_table() -> str:
    """``| scenario | what it is |``: every preset (other names of the same preset in brackets)."""
    names: dict[int, list[str]] = {}
    for name, scenario in SCENARIOS.items():
        names.setdefault(id(scenario), []).append(name)
    rows = []
    for scenario in {id(s): s for s in SCENARIOS.values()}.values():
        aliases = [n for n in names[id(scenario)] if n != scenario.name]
        label = f"`{scenario.name}`" + (
            " (= " + ", ".join(f"`{a}`" for a in aliases) + ")" if aliases else ""
        )
        rows.append([label, _cell(scenario.description)])
    return _table(["scenario", "what it is"], rows)


def behavior_table() -> str:
    """``| tv_behavior | what the TV does |``: every registered opponent."""
    rows = []
    for name, cls in BEHAVIORS.items():
        doc = inspect.getdoc(cls)
        if not doc:
            raise ValueError(f"behaviour class {cls.__name__} has no docstring")
        rows.append([f"`{name}`", _cell(summary(doc))])
    return _table(["`tv_behavior`", "what the TV does"], rows)


def reward_table() -> str:
    """``| term | value | default weight |``: every reward term."""
    docs = field_docs(RewardWeights)
    rows = [
        [f"`{f.name}`", _cell(docs[f.name]), f"{_default(f):g}"] for f in dataclasses.fields(RewardWeights)
    ]
    return _table(["term", "value", "default weight"], rows)


def config_table() -> str:
    """``| key | default | meaning |``: every config field."""
    docs = field_docs(OvertakeConfig)
    rows = [
        [f"`{f.name}`", f"`{_literal(_default(f))}`", _cell(docs[f.name])]
        for f in dataclasses.fields(OvertakeConfig)
    ]
    return _table(["key", "default", "meaning"], rows)


TABLES: dict[str, Callable[[], str]] = {
    "scenarios": scenario_table,
    "reward": reward_table,
    "config": config_table,
    "behaviors": behavior_table,
}
"""Region name -> table generator."""


# --- README regions --------------------------------------------------------------------
def markers(name: str) -> tuple[str, str]:
    return f"<!-- BEGIN generated:{name} -->", f"<!-- END generated:{name} -->"


def marked(name: str, content: str) -> str:
    """The full marked region ``name`` around ``content``: begin marker, content, end marker.

    Blank lines around the content keep Markdown from reading a marker as a table row.
    """
    begin, end = markers(name)
    return f"{begin}\n\n{content.rstrip(chr(10))}\n\n{end}"


def region(name: str) -> str:
    """The full marked region for table ``name``."""
    return marked(name, TABLES[name]())


def replace_region(text: str, name: str, content: str) -> str:
    """``text`` with its marked region ``name`` holding ``content``; ValueError if it has no markers."""
    match = _region_pattern(name).search(text)
    if match is None:
        begin, end = markers(name)
        raise ValueError(f"no marked region {begin} ... {end}; add the markers first")
    return text[: match.start()] + marked(name, content) + text[match.end() :]


def _region_pattern(name: str) -> re.Pattern[str]:
    begin, end = markers(name)
    return re.compile(re.escape(begin) + r"\n.*?" + re.escape(end), re.DOTALL)


def find_region(text: str, name: str) -> str | None:
    """The marked region for ``name`` in ``text`` as it stands, or ``None`` if it has no markers."""
    match = _region_pattern(name).search(text)
    return None if match is None else match.group(0)


def update_regions(text: str, names: Sequence[str] = tuple(TABLES)) -> str:
    """``text`` with each named region replaced by the current table; missing markers raise."""
    matches = {name: _region_pattern(name).search(text) for name in names}
    missing = [name for name, match in matches.items() if match is None]
    if missing:
        lines = "\n".join(f"  {b}\n  {e}" for b, e in map(markers, missing))
        raise ValueError(f"no marked region for {', '.join(missing)}; add the markers first:\n{lines}")
    for name in names:
        text = replace_region(text, name, TABLES[name]())
    return text


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m gp_overtake_env.docs",
        description="Print the generated Markdown tables, or update a file's.",
    )
    parser.add_argument(
        "tables", nargs="*", metavar="NAME", help=f"tables to use (default: all of {list(TABLES)})"
    )
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument("--write", metavar="FILE", type=Path, help="rewrite FILE's marked regions in place")
    mode.add_argument("--check", metavar="FILE", type=Path, help="exit 1 if FILE's marked regions are stale")
    args = parser.parse_args(argv)
    unknown = [name for name in args.tables if name not in TABLES]
    if unknown:
        parser.error(f"unknown table(s) {unknown}; valid: {list(TABLES)}")
    names = args.tables or list(TABLES)
    if args.write is None and args.check is None:
        print("\n\n".join(TABLES[name]() for name in names))
        return 0
    path: Path = args.write or args.check
    text = path.read_text(encoding="utf-8")
    try:
        new = update_regions(text, names)
    except ValueError as exc:
        print(f"{path}: {exc}", file=sys.stderr)
        return 2
    if args.check is not None:
        stale = [name for name in names if find_region(text, name) != region(name)]
        if stale:
            print(f"{path}: out of date: {', '.join(stale)}; run {REGEN_COMMAND}", file=sys.stderr)
            return 1
        return 0
    if new != text:
        path.write_text(new, encoding="utf-8")
        print(f"{path}: updated {', '.join(names)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
