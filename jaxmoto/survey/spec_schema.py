"""The structure of a TOML survey definition: its tables, keys and value types, checked by msgspec.

:func:`convert` turns the nested dicts into these frozen tables or raises :class:`SpecError`
with one line naming the key in dotted form (``speeds.count must be an integer, got 'ten'``,
``unknown key speeds.'step'``).  What the values mean (ranges, domains, grid and sampling rules,
the base design) is checked by :meth:`jaxmoto.survey.spec.SurveySpec.validate`.  The defaults
here are those of the spec's dataclasses (a test compares them).
"""

from __future__ import annotations

import re
from typing import Any

import msgspec

__all__ = ["AxisTable", "ObjectiveTable", "SpecError", "SpecTable", "convert"]


class SpecError(ValueError):
    """An invalid survey definition; the message names the offending key."""


class _Table(msgspec.Struct, forbid_unknown_fields=True, frozen=True):
    """A TOML table: a key not declared here is an error."""


class SpeedsTable(_Table):
    start: float
    stop: float
    count: int
    bracket_step: float = 0.25


class SamplingTable(_Table):
    method: str = "grid"  # one of METHODS: checked with the other rules in validate()
    count: int | None = None
    seed: int = 0


class StoreTable(_Table):
    eigenvalues: bool = False
    max_real: bool = False
    gains: bool = False
    gradients: tuple[str, ...] = ()  # per-design quantity names: validate() checks them against the model


class RerunTable(_Table):
    map: tuple[str, ...] | None = None  # two names: validate() says which two are allowed
    root_loci: tuple[int, ...] = (0,)


class AxisTable(_Table):
    min: float | None = None
    max: float | None = None
    count: int | None = None
    values: tuple[float, ...] | None = None


class ObjectiveTable(_Table):
    """``[objective]`` (:mod:`jaxmoto.survey.objective`): what :func:`jaxmoto.optimize` optimises."""

    quantity: str
    sense: str | None = None
    target: float | None = None
    constraints: tuple[str, ...] = ()
    starts: int = 16
    iterations: int = 200
    learning_rate: float = 0.05
    top: int = 10


class SpecTable(_Table):
    name: str
    model: Any  # a name, an import path "package.module:MODEL", or a jaxmoto.LinearModel
    speeds: SpeedsTable
    base: str | None = None
    consistent: tuple[str, ...] = ()
    chunk: int = 256
    sampling: SamplingTable = SamplingTable()
    store: StoreTable = StoreTable()
    rerun: RerunTable = RerunTable()
    objective: ObjectiveTable | None = None
    # Tables keyed by parameter name are converted entry by entry (AxisTable, float): msgspec
    # names a dict entry in its error path as "[...]", which would lose the parameter's name.
    parameters: dict[str, Any] = {}
    overrides: dict[str, Any] = {}


def convert(data, type_, where: str = ""):
    """``data`` as ``type_`` (a table class or a plain type); ``where``: its dotted key, for errors."""
    try:
        return msgspec.convert(data, type_)
    except msgspec.ValidationError as exc:
        raise SpecError(_message(str(exc), data, type_, where)) from None


_EXPECTED = {"int": "an integer", "float": "a number", "str": "a string", "bool": "true or false",
             "object": "a table", "array": "an array"}  # fmt: skip
_AT = re.compile(r"^(?P<what>.*?)(?: - at `\$(?P<path>.*)`)?$")
_STEP = re.compile(r"\.(\w+)|\[(\d+)\]")


def _message(text: str, data, type_, where: str) -> str:
    """One line in the project's terms from msgspec's ``"Expected `int`, got `str` - at `$.speeds.count`"``."""
    m = _AT.match(text)
    what, steps = m["what"], _STEP.findall(m["path"] or "")
    key = ".".join(filter(None, [where, *(name or f"[{i}]" for name, i in steps)])).replace(".[", "[")
    prefix = f"{key}." if key else ""
    if field := re.fullmatch(r"Object contains unknown field `(.*)`", what):
        table = _table_at(type_, steps)
        allowed = ", ".join(sorted(table.__struct_fields__)) if table else "?"
        return f"unknown key {prefix}{field[1]!r} in survey spec; allowed: {allowed}"
    if field := re.fullmatch(r"Object missing required field `(.*)`", what):
        return f"survey spec is missing the required key {prefix}{field[1]!r}"
    if expected := re.match(r"Expected `(.*?)(?: \| null)?`", what):
        got = _value_at(data, steps)
        return f"{key or 'survey spec'} must be {_EXPECTED.get(expected[1], expected[1])}, got {got!r}"
    return f"{key or 'survey spec'}: {what}"


def _table_at(type_, steps):
    for name, _ in steps:
        fields = {f.name: f.type for f in msgspec.structs.fields(type_)}
        type_ = fields.get(name)
    return type_ if isinstance(type_, type) and issubclass(type_, _Table) else None


def _value_at(data, steps):
    for name, i in steps:
        data = data[name] if name else data[int(i)]
    return data
