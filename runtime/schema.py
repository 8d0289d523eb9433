"""Declarative schemas for TOML input: every key checked at load, one-line errors (issue 14).

A schema is a tree of field specs.  `Table` holds named fields (unknown keys are errors that
list the valid ones), `MapOf` a table whose keys the user chooses (``q0 = { yaw = 0.1 }``,
``[agents.<name>]``), `ListOf` a list; the leaves are `Number` (finite by default, optional
range, optionally an integer), `Text` (optional choices) and `Flag` (true / false).  Every spec
has a ``doc`` string, so a schema also documents its file format.

    SCHEMA = Table({
        "duration": Number(min=0, min_open=True, doc="s"),
        "agents": MapOf(Table({"model": Text(required=True), ...}), min_len=1, max_len=2),
        "options": Table({...}),
    })
    clean = validate(data, SCHEMA, file="my.toml")   # or raises SchemaError

`validate` returns a copy with numbers normalised (TOML integers become floats for `Number`,
stay ints for ``Number(integer=True)``); keys that are absent stay absent (defaults belong to
the code that reads the data).  The first problem raises `SchemaError` with a message naming
the file, the table and the key, and saying what is expected:

    my.toml [agents.dog.controller]: key 'kp': must be a finite number, got nan
    my.toml [agents.dog]: key 'q0.z': must be a finite number, got inf
    my.toml [agents.dog]: key 'pose': must be one of 'zero', 'stand', 'gait', got 'sit'
    my.toml [options]: unknown key(s) ['rk_order']; valid keys: [...]

To add a section (e.g. ``[leash]``), add a ``Table`` to the parent's fields; `malformed` lists,
for any spec, values it must reject, so a test can feed every key wrong values without knowing
the section (tests/test_scenario_schema.py does).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any


class SchemaError(ValueError):
    """A value that does not fit its schema; the message names file, table and key."""


def _show(value: Any) -> str:
    if isinstance(value, str):
        return repr(value)
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, dict):
        return "a table"
    if isinstance(value, list):
        return "a list"
    return repr(value)


@dataclass(frozen=True)
class Where:
    """Position of a value: file, table path (``agents.dog``) and key path (``q0.z``)."""

    file: str
    table: str = ""
    key: str = ""

    def prefix(self) -> str:
        return f"{self.file} [{self.table}]" if self.table else f"{self.file}"

    def fail(self, problem: str) -> SchemaError:
        return SchemaError(f"{self.prefix()}: key '{self.key}': {problem}" if self.key else f"{self.prefix()}: {problem}")

    def child_key(self, key: str) -> "Where":
        return Where(self.file, self.table, f"{self.key}.{key}" if self.key else key)

    def item(self, i: int) -> "Where":
        return Where(self.file, self.table, f"{self.key}[{i}]")

    def item_table(self, i: int) -> "Where":
        """Item i of a list of tables, as a table of its own ([safety.moving[0]])."""
        base = f"{self.table}.{self.key}" if self.key and self.table else (self.key or self.table)
        return Where(self.file, f"{base}[{i}]")

    def child_table(self, key: str) -> "Where":
        base = f"{self.table}.{self.key}" if self.key and self.table else (self.key or self.table)
        return Where(self.file, f"{base}.{key}" if base else key)


@dataclass(frozen=True)
class Spec:
    doc: str = field(default="", kw_only=True)
    required: bool = field(default=False, kw_only=True)

    def check(self, value: Any, where: Where) -> Any:  # pragma: no cover - abstract
        raise NotImplementedError

    def malformed(self) -> list[Any]:
        """Values this spec rejects (for tests)."""
        return []


@dataclass(frozen=True)
class Number(Spec):
    """A finite number (a TOML integer or float, never a boolean) in an optional range."""

    min: float | None = None
    max: float | None = None
    min_open: bool = False  # exclusive lower bound
    max_open: bool = False
    integer: bool = False

    def describe(self) -> str:
        what = "an integer" if self.integer else "a finite number"
        parts = []
        if self.min is not None:
            parts.append(f"{'>' if self.min_open else '>='} {self.min:g}")
        if self.max is not None:
            parts.append(f"{'<' if self.max_open else '<='} {self.max:g}")
        return what + (" " + " and ".join(parts) if parts else "")

    def check(self, value: Any, where: Where) -> Any:
        ok_type = isinstance(value, int) if self.integer else isinstance(value, (int, float))
        if isinstance(value, bool) or not ok_type:
            raise where.fail(f"must be {self.describe()}, got {_show(value)}")
        if not math.isfinite(value):
            raise where.fail(f"must be {self.describe()}, got {value}")
        lo_bad = self.min is not None and (value <= self.min if self.min_open else value < self.min)
        hi_bad = self.max is not None and (value >= self.max if self.max_open else value > self.max)
        if lo_bad or hi_bad:
            raise where.fail(f"must be {self.describe()}, got {value:g}")
        return int(value) if self.integer else float(value)

    def malformed(self) -> list[Any]:
        bad: list[Any] = ["text", True, float("nan"), float("inf"), -float("inf"), [1.0]]
        if self.integer:
            bad.append(1.5)
        if self.min is not None:
            bad.append(self.min if self.min_open else self.min - 1.0)
        if self.max is not None:
            bad.append(self.max if self.max_open else self.max + 1.0)
        return bad


@dataclass(frozen=True)
class Text(Spec):
    """A string, optionally one of `choices`."""

    choices: tuple[str, ...] | None = None

    def check(self, value: Any, where: Where) -> Any:
        if self.choices is not None and value not in self.choices:
            listed = ", ".join(repr(c) for c in self.choices)
            raise where.fail(f"must be one of {listed}, got {_show(value)}")
        if not isinstance(value, str):
            raise where.fail(f"must be a string, got {_show(value)}")
        return value

    def malformed(self) -> list[Any]:
        return [3, True, [1]] + (["no-such-choice"] if self.choices else [])


@dataclass(frozen=True)
class Flag(Spec):
    """true or false."""

    def check(self, value: Any, where: Where) -> Any:
        if not isinstance(value, bool):
            raise where.fail(f"must be true or false, got {_show(value)}")
        return value

    def malformed(self) -> list[Any]:
        return ["yes", 1, float("nan")]


@dataclass(frozen=True)
class ListOf(Spec):
    """A list of `item`s with an optional length range."""

    item: Spec = field(default_factory=Spec)
    min_len: int = 0
    max_len: int | None = None

    def check(self, value: Any, where: Where) -> Any:
        if not isinstance(value, list):
            raise where.fail(f"must be a list, got {_show(value)}")
        if len(value) < self.min_len or (self.max_len is not None and len(value) > self.max_len):
            span = f"{self.min_len}..{self.max_len}" if self.max_len is not None else f"at least {self.min_len}"
            raise where.fail(f"must have {span} entries, got {len(value)}")
        if isinstance(self.item, Table):  # a list of tables ([[parent.key]]): each item is a table of its own
            for i, v in enumerate(value):
                if not isinstance(v, dict):
                    raise where.item(i).fail(f"must be a table, got {_show(v)}")
            return [self.item.check(v, where.item_table(i)) for i, v in enumerate(value)]
        return [self.item.check(v, where.item(i)) for i, v in enumerate(value)]

    def malformed(self) -> list[Any]:
        if isinstance(self.item, Table):
            return ["text", 3, ["text"]]
        return ["text", 3] + [[b] for b in self.item.malformed()[:3]]


@dataclass(frozen=True)
class MapOf(Spec):
    """A table with keys of the user's choosing, each value a `value` spec (a nested `Table`
    value makes each entry a sub-table ``[parent.<key>]``)."""

    value: Spec = field(default_factory=Spec)
    min_len: int = 0
    max_len: int | None = None
    key_doc: str = "name"

    def check(self, value: Any, where: Where) -> Any:
        if not isinstance(value, dict):
            raise where.fail(f"must be a table of <{self.key_doc}> = value entries, got {_show(value)}")
        if len(value) < self.min_len:
            raise where.fail(f"needs at least {self.min_len} entr{'y' if self.min_len == 1 else 'ies'} "
                             f"(<{self.key_doc}>), got {len(value)}")
        if self.max_len is not None and len(value) > self.max_len:
            raise where.fail(f"allows at most {self.max_len} entries (<{self.key_doc}>), got {len(value)}: "
                             f"{list(value)}")
        if isinstance(self.value, Table):
            return {k: self.value.check(v, where.child_table(k)) for k, v in value.items()}
        return {k: self.value.check(v, where.child_key(k)) for k, v in value.items()}

    def malformed(self) -> list[Any]:
        if isinstance(self.value, Table):
            return ["text", 3]
        return ["text", 3] + [{"k": b} for b in self.value.malformed()[:4]]


@dataclass(frozen=True)
class Table(Spec):
    """Named fields; unknown keys are errors that list the valid ones; `required` fields
    must be present."""

    fields: dict[str, Spec] = field(default_factory=dict)

    def check(self, value: Any, where: Where) -> Any:
        if not isinstance(value, dict):
            raise where.fail(f"must be a table, got {_show(value)}")
        here = Where(where.file, where.table)
        unknown = sorted(set(value) - set(self.fields))
        if unknown:
            raise SchemaError(f"{here.prefix()}: unknown key(s) {unknown}; valid keys: {sorted(self.fields)}")
        for key, spec in self.fields.items():
            if spec.required and key not in value:
                raise Where(where.file, where.table, key).fail(f"is required ({spec.doc})" if spec.doc else
                                                               "is required")
        out = {}
        for key, v in value.items():
            spec = self.fields[key]
            at = here.child_table(key) if isinstance(spec, Table) else Where(where.file, where.table, key)
            out[key] = spec.check(v, at)
        return out

    def malformed(self) -> list[Any]:
        return ["text", 3, {"no_such_key": 1}]

    def leaves(self, prefix: tuple[str, ...] = ()) -> list[tuple[tuple[str, ...], Spec]]:
        """(path, spec) of every field, nested tables and map-of-table entries expanded with
        a placeholder key ``<name>``."""
        out = []
        for key, spec in self.fields.items():
            path = prefix + (key,)
            out.append((path, spec))
            if isinstance(spec, Table):
                out.extend(spec.leaves(path))
            elif isinstance(spec, MapOf) and isinstance(spec.value, Table):
                out.extend(spec.value.leaves(path + ("<name>",)))
            elif isinstance(spec, ListOf) and isinstance(spec.item, Table):
                out.extend(spec.item.leaves(path + ("<item>",)))
        return out


def validate(data: Any, schema: Table, file: str) -> Any:
    """Check `data` (parsed TOML) against `schema`; return the normalised copy or raise
    SchemaError naming `file`, the table and the key."""
    return schema.check(data, Where(file))


def check_value(value: Any, spec: Spec, file: str, table: str, key: str) -> Any:
    """Check one value given outside a file (e.g. a command-line override)."""
    return spec.check(value, Where(file, table, key))
