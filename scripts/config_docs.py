#!/usr/bin/env python
"""Field tables of the config dataclasses a user sets, generated into the docs pages.

    python scripts/config_docs.py           # rewrite every table in its page
    python scripts/config_docs.py --check   # exit 1 naming each table or row that is missing, stale or unknown

Each table sits in its page between the lines `<!-- fields:NAME -->` and `<!-- /fields:NAME -->` (`TABLES` names
them). A row is one field as the command line spells it (`--policy.tokenizer_path`), its default and its meaning:
the field's `help` metadata, else the comment beside it in the source, read with draccus's own docstring parser
(the text `--help` prints; `---- section ----` header lines are dropped). Every field a class of this package
declares gets a row, and one without a comment is an error naming the class and the field. Fields inherited from
a LeRobot base class (`PreTrainedConfig`, `EnvConfig`, `RobotConfig`, ...) are one line naming them and linking
LeRobot's source. A nested dataclass field is expanded under its own prefix (`--dataset.repo_id`), or, when the
table says where its fields are listed (`see`), one row pointing there.

The tables are built from the classes at run time, so a field that is added, renamed or removed shows up in the
next `--check` as a missing row, a stale row or a row that no longer exists.
"""

from __future__ import annotations

import argparse
import dataclasses
import enum
import importlib
import importlib.metadata
import inspect
import logging
import re
import sys
from dataclasses import dataclass
from pathlib import Path

from draccus.wrappers.docstring import get_attribute_docstring, get_preferred_help_text

logger = logging.getLogger("config_docs")

REPO = Path(__file__).resolve().parents[1]
OWN_PACKAGE = "lerobot_baat"
LEROBOT_PACKAGE = "lerobot"
HEADER = ("| field | default | meaning |", "|---|---|---|")
SECTION_HEADER = re.compile(r"^-{2,}.*-{2,}$")  # "---- decoding at inference ----": groups fields, describes none
BLOCK = re.compile(r"<!-- fields:(?P<name>[\w.-]+) -->\n(?P<body>.*?)<!-- /fields:(?P=name) -->", re.DOTALL)
ROW_KEY = re.compile(r"^\| `(?P<key>[^`]+)` \|")


@dataclass(frozen=True)
class Table:
    name: str  # the marker name, <!-- fields:NAME -->
    page: str  # the docs page holding it, relative to the checkout
    target: str | type  # "module:Class", or the class itself
    prefix: str  # how the command line spells the class's fields: "--policy." (a top-level config: "--")
    # nested dataclass field -> where its fields are listed (Markdown): one row pointing there, not its fields
    see: tuple[tuple[str, str], ...] = ()

    def config_class(self) -> type:
        if isinstance(self.target, type):
            return self.target
        module, _, name = self.target.partition(":")
        return getattr(importlib.import_module(module), name)


TOKENIZER_FIELDS = "[tokenizer fields](tokenizer.md#tokenizer-fields)"
TABLES = (
    *(Table(f"tokenizer.{name}", "docs/tokenizer.md", f"lerobot_baat.tokenizer.config:{cls}", "--tokenizer.")
      for name, cls in (("baat", "BAATTokenizerConfig"), ("oat", "OATTokenizerConfig"), ("bin", "BinTokenizerConfig"),
                        ("fast", "FastTokenizerConfig"))),
    Table("train_tokenizer", "docs/tokenizer.md", "lerobot_baat.tokenizer.train:TrainTokenizerConfig", "--",
          see=(("tokenizer", "[tokenizer fields](#tokenizer-fields)"),)),
    Table("policy.baat", "docs/policy.md", "lerobot_baat.policy.configuration_baat:BAATConfig", "--policy.",
          see=(("tokenizer", TOKENIZER_FIELDS),)),
    Table("scheduler.baat_two_stage", "docs/policy.md", "lerobot_baat.policy.schedulers:BAATTwoStageSchedulerConfig",
          "--scheduler."),
    Table("policy.mlp_bc", "docs/policy.md", "lerobot_baat.baselines.mlp_bc.configuration_mlp_bc:MLPBCConfig",
          "--policy."),
    Table("env.metaworld_state", "docs/environments.md",
          "lerobot_baat.benchmark.envs.metaworld_state:MetaworldStateEnvConfig", "--env."),
    Table("env.aloha_state", "docs/environments.md", "lerobot_baat.benchmark.envs.aloha_state:AlohaStateEnvConfig",
          "--env."),
    Table("record.metaworld", "docs/environments.md", "lerobot_baat.benchmark.record_metaworld:RecordMetaworldConfig",
          "--"),
    Table("record.aloha", "docs/environments.md", "lerobot_baat.benchmark.record_aloha:RecordAlohaConfig", "--"),
    Table("robot.baat_sim", "docs/deployment.md", "lerobot_baat.benchmark.sim_robot.config_baat_sim:BAATSimConfig",
          "--robot."),
    Table("policy_server", "docs/deployment.md", "lerobot.async_inference.configs:PolicyServerConfig", "--"),
)


class MissingComment(ValueError):
    """Fields of this package's classes that have no comment to document them."""


@dataclass(frozen=True)
class Row:
    key: str  # the flag: `--policy.tokenizer_path`
    text: str  # the whole Markdown row


# ------------------------------------------------------------------------------------------ reading a class
def declaring_class(cls: type, name: str) -> type:
    """The first class of `cls`'s MRO that declares field `name` itself."""
    for klass in inspect.getmro(cls):
        if name in klass.__dict__.get("__annotations__", {}):
            return klass
    return cls


def is_lerobot_base(klass: type, root: type) -> bool:
    """A LeRobot base class of `root`: its fields are summarized, not listed."""
    return klass is not root and klass.__module__.split(".")[0] == LEROBOT_PACKAGE


def comment_of(klass: type, f: dataclasses.Field) -> str:
    """The field's documentation: its `help` metadata, else the comment beside it (draccus's reading) in the
    first class of `klass`'s MRO that comments it (a subclass may redeclare a field only to change its default)."""
    text = f.metadata.get("help") or ""
    for owner in inspect.getmro(klass):
        if text or f.name not in owner.__dict__.get("__annotations__", {}):
            continue
        text = get_preferred_help_text(get_attribute_docstring(owner, f.name)) or ""
    lines = [line.strip() for line in text.splitlines()]
    return " ".join(line for line in lines if line and not SECTION_HEADER.match(line))


def default_of(f: dataclasses.Field):
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    return dataclasses.MISSING


def cli_value(value) -> str:
    """A value as draccus reads it on the command line (true / false, null, [a, b], {k: v})."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if value is None:
        return "null"
    if isinstance(value, enum.Enum):
        return str(value.value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(cli_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k}: {cli_value(v)}" for k, v in value.items()) + "}"
    if dataclasses.is_dataclass(value):
        return cli_value({f.name: getattr(value, f.name) for f in dataclasses.fields(value)})
    if isinstance(value, str):
        return value if value else '""'
    return str(value)


def markdown_cell(text: str) -> str:
    """`|` escaped everywhere (GFM tables split on it, code spans included); `<` outside code spans, where it
    would open an HTML tag."""
    parts = text.replace("|", "\\|").split("`")
    return "`".join(p if i % 2 else p.replace("<", "&lt;") for i, p in enumerate(parts))


def code(value: str) -> str:
    return f"`` {value} ``" if "`" in value else f"`{value}`"


# ------------------------------------------------------------------------------------------ rendering
def table_rows(cls: type, prefix: str, see: dict[str, str]) -> tuple[list[Row], list[str], set[type]]:
    """Rows of `cls`'s own fields (nested dataclasses expanded), the comment-less fields, and the LeRobot bases
    whose fields are summarized instead."""
    rows, missing, bases = [], [], set()
    for f in dataclasses.fields(cls):
        klass = declaring_class(cls, f.name)
        if is_lerobot_base(klass, cls):
            bases.add(klass)
            continue
        default = default_of(f)
        flag = f"{prefix}{f.name}"
        if dataclasses.is_dataclass(default) and f.name not in see:
            sub_rows, sub_missing, sub_bases = table_rows(type(default), f"{flag}.", {})
            rows += sub_rows
            missing += sub_missing
            bases |= sub_bases
            continue
        meaning = comment_of(klass, f)
        if not meaning:
            missing.append(f"{klass.__name__}.{f.name}")
        if f.name in see:
            flag, shown, meaning = f"{flag}.*", "", f"{meaning} Its fields: {see[f.name]}."
        else:
            shown = "required" if default is dataclasses.MISSING else code(cli_value(default))
        rows.append(Row(flag, f"| {code(flag)} | {shown} | {markdown_cell(meaning)} |"))
    return rows, missing, bases


def lerobot_source_url(klass: type) -> str:
    version = importlib.metadata.version(LEROBOT_PACKAGE)
    path = klass.__module__.replace(".", "/")
    return f"https://github.com/huggingface/lerobot/blob/v{version}/src/{path}.py"


def inherited_line(cls: type, prefix: str, bases: set[type]) -> str | None:
    """One line naming the fields `cls` takes from LeRobot's base classes, linking their source."""
    if not bases:
        return None
    own = {f.name for f in dataclasses.fields(cls) if not is_lerobot_base(declaring_class(cls, f.name), cls)}
    inherited = [f.name for f in dataclasses.fields(cls) if f.name not in own]
    links = ", ".join(f"[`{b.__name__}`]({lerobot_source_url(b)})" for b in sorted(bases, key=lambda b: b.__name__))
    flags = ", ".join(f"`{prefix}{name}`" for name in inherited)
    return f"Inherited from LeRobot's {links}, documented there: {flags}."


def render(table: Table) -> tuple[str, list[Row], list[str]]:
    """The block's Markdown (between its marker lines), its rows, and its comment-less fields."""
    cls = table.config_class()
    rows, missing, bases = table_rows(cls, table.prefix, dict(table.see))
    lines = [*HEADER, *(r.text for r in rows)]
    extra = inherited_line(cls, table.prefix, bases)
    if extra:
        lines += ["", extra]
    return "\n".join(lines) + "\n", rows, missing


def render_strict(table: Table) -> str:
    """`render`'s Markdown; a MissingComment naming every field of this package without a comment."""
    body, _, missing = render(table)
    if missing:
        raise MissingComment(f"table {table.name}: no comment beside " + ", ".join(missing)
                             + " (document each field with a comment above it)")
    return body


# ------------------------------------------------------------------------------------------ pages
def page_rows(body: str) -> dict[str, str]:
    rows = {}
    for line in body.splitlines():
        m = ROW_KEY.match(line)
        if m:
            rows[m["key"]] = line
    return rows


def compare_block(table: Table, found: str, expected: str, rows: list[Row]) -> list[str]:
    """What differs between a page's block and the rendered one, row by row."""
    where = f"{table.page} [fields:{table.name}]"
    listed = page_rows(found)
    problems = [f"{where}: {r.key} is missing" for r in rows if r.key not in listed]
    problems += [f"{where}: {r.key} is stale (default or meaning changed)" for r in rows
                 if r.key in listed and listed[r.key] != r.text]
    keys = {r.key for r in rows}
    problems += [f"{where}: {key} is listed but no longer exists" for key in listed if key not in keys]
    if not problems and found != expected:
        problems.append(f"{where}: header, row order or inherited-fields line is stale")
    return problems


def check_page(page: str, text: str, tables: list[Table]) -> list[str]:
    """Problems of one page's text against the tables that belong in it (a block naming none of `TABLES` is one)."""
    problems = []
    blocks = {m["name"]: m["body"] for m in BLOCK.finditer(text)}
    known = {t.name for t in (*TABLES, *tables)}
    for name in blocks:
        if name not in known:
            problems.append(f"{page} [fields:{name}]: the block names no table of scripts/config_docs.py")
    for table in tables:
        body, rows, missing = render(table)
        problems += [f"{page} [fields:{table.name}]: {field} has no comment in the source" for field in missing]
        if table.name not in blocks:
            problems.append(f"{page} [fields:{table.name}]: the block is missing (add its two marker lines)")
            continue
        problems += compare_block(table, blocks[table.name], body, rows)
    return problems


def update_page(text: str, tables: list[Table]) -> str:
    """The page with each of its tables rendered anew between its markers."""
    bodies = {t.name: render_strict(t) for t in tables}

    def replace(m: re.Match) -> str:
        name = m["name"]
        body = bodies.get(name, m["body"])
        return f"<!-- fields:{name} -->\n{body}<!-- /fields:{name} -->"

    return BLOCK.sub(replace, text)


def tables_by_page(tables=TABLES) -> dict[str, list[Table]]:
    pages: dict[str, list[Table]] = {}
    for table in tables:
        pages.setdefault(table.page, []).append(table)
    return pages


def check(root: Path = REPO, tables=TABLES) -> list[str]:
    """Every problem of the pages under `root` against `tables`; [] when the docs are current."""
    problems = []
    for page, page_tables in tables_by_page(tables).items():
        path = root / page
        if not path.is_file():
            problems.append(f"{page}: the page does not exist (tables {[t.name for t in page_tables]})")
            continue
        problems += check_page(page, path.read_text(), page_tables)
    return problems


def write(root: Path = REPO, tables=TABLES) -> list[str]:
    """Rewrite the tables in their pages; returns what is left to fix by hand (missing blocks, comments...)."""
    for page, page_tables in tables_by_page(tables).items():
        path = root / page
        if path.is_file():
            text = path.read_text()
            new = update_page(text, page_tables)
            if new != text:
                path.write_text(new)
                logger.info("rewrote the field tables of %s", page)
    return check(root, tables)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                     epilog="Tables: " + ", ".join(f"{t.name} ({t.page})" for t in TABLES))
    parser.add_argument("--check", action="store_true",
                        help="change nothing; exit 1 naming every page, table and field that is missing, stale or "
                             "listed but no longer existing")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(name)s: %(message)s")
    try:
        problems = check() if args.check else write()
    except MissingComment as err:
        logger.error("%s", err)
        return 1
    for problem in problems:
        logger.error("%s", problem)
    if problems:
        logger.error("%d problem(s)%s", len(problems), "; `python scripts/config_docs.py` rewrites the tables"
                     if args.check else "")
        return 1
    logger.info("%d field tables are current", len(TABLES))
    return 0


if __name__ == "__main__":
    sys.exit(main())
