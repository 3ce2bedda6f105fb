"""Strict reading of case files (TOML) into frozen dataclasses.

A case file has one table per concern (``[cell]``, ``[grains]``, ``[preparation]``, ...). Each
table maps onto one frozen dataclass, whose fields carry their unit in their name
(``r_out_m``, ``overpressure_pa``). Reading is strict, because a silently ignored or defaulted
key is the worst kind of bug in a parameter study:

- a key the dataclass does not have is refused, with the closest valid names suggested
  (so ``r_out_mm = 225`` is reported as unknown, "did you mean r_out_m?");
- a required field (no default) that is missing is refused;
- a value of the wrong type is refused (an integer is accepted where a float is expected,
  a bool is never accepted as a number);
- the dataclass's own ``__post_init__`` then checks ranges; its ValueError is turned into a
  ``UserError`` that names the file and the table.

Only the driver reads files; kernels receive the dataclasses.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import sys
import types
import typing
from pathlib import Path
from typing import Any, Mapping, TypeVar

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from coupling.errors import UserError

T = TypeVar("T")


#: The tables a case file may hold (coupling.run.case.TABLES maps each to its dataclass).
#: Here, in the shared layer, so that ``heleshaw prepare``, which reads only [cell] and
#: [packing], refuses the same unknown tables as ``heleshaw run``.
CASE_TABLES = ("cell", "packing", "injection", "gas", "grains", "friction", "numerics", "output",
               "measure", "solver", "engine")


def read_toml(path: str | Path) -> dict[str, Any]:
    """Parse a TOML file; a missing, unreadable or malformed file is a UserError naming it.

    Not UTF-8 (a binary file, a Latin-1 comment, a picture given as the case) is malformed
    TOML too, reported with the byte offset where the decoding failed.
    """
    p = Path(path)
    if p.is_dir():
        p = p / "case.toml"
    if not p.is_file():
        raise UserError(f"case file not found: {p}")
    try:
        with open(p, "rb") as fh:
            return tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise UserError(f"{p}: not valid TOML: {exc}") from None
    except UnicodeDecodeError as exc:
        raise UserError(f"{p}: not valid TOML: not UTF-8 text (byte 0x{exc.object[exc.start]:02x} "
                        f"at offset {exc.start})") from None
    except OSError as exc:
        raise UserError(f"{p}: cannot read: {exc.strerror or exc}") from None


def _type_ok(value: Any, annot: Any) -> bool:
    origin = typing.get_origin(annot)
    if annot is Any:
        return True
    if origin is typing.Union or origin is types.UnionType:      # Optional[X] and X | None
        return any(_type_ok(value, a) for a in typing.get_args(annot))
    if annot is type(None):
        return value is None
    if annot is float:
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if annot is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if annot is bool:
        return isinstance(value, bool)
    if annot is str:
        return isinstance(value, str)
    if origin in (tuple, list):
        args = typing.get_args(annot)
        if not isinstance(value, (list, tuple)):
            return False
        if origin is tuple and args and args[-1] is not Ellipsis:
            return len(value) == len(args) and all(_type_ok(v, a) for v, a in zip(value, args))
        inner = args[0] if args else Any
        return all(_type_ok(v, inner) for v in value)
    if isinstance(annot, type):
        return isinstance(value, annot)
    return True


def _type_name(annot: Any) -> str:
    if typing.get_origin(annot) in (typing.Union, types.UnionType):
        return " or ".join("absent" if a is type(None) else _type_name(a) for a in typing.get_args(annot))
    return getattr(annot, "__name__", str(annot).replace("typing.", ""))


def from_table(cls: type[T], table: Mapping[str, Any] | None, where: str) -> T:
    """Build the frozen dataclass ``cls`` from a TOML table, strictly.

    ``where`` names the table in messages, e.g. ``"cases/quickstart/case.toml [cell]"``.
    """
    table = dict(table or {})
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    hints = typing.get_type_hints(cls)
    for key in table:
        if key not in fields:
            close = difflib.get_close_matches(key, list(fields), n=2, cutoff=0.6)
            hint = f" (did you mean {' or '.join(close)}?)" if close else \
                f" (valid keys: {', '.join(sorted(fields))})"
            raise UserError(f"{where}: unknown key '{key}'{hint}")
    kwargs: dict[str, Any] = {}
    for name, f in fields.items():
        if name not in table:
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                raise UserError(f"{where}: missing required key '{name}'")
            continue
        value = table[name]
        annot = hints.get(name, Any)
        if not _type_ok(value, annot):
            raise UserError(f"{where}: key '{name}' must be {_type_name(annot)}, got {value!r}")
        if isinstance(value, float) and not math.isfinite(value):
            raise UserError(f"{where}: key '{name}' must be finite, got {value!r}")
        if isinstance(value, list):
            value = tuple(value)
        kwargs[name] = value
    try:
        return cls(**kwargs)
    except (ValueError, TypeError) as exc:
        raise UserError(f"{where}: {exc}") from None


def require_positive(obj: Any, *names: str) -> None:
    """For a parameter dataclass's __post_init__: each named field is a positive finite
    number (bool refused); ValueError naming the field otherwise."""
    for name in names:
        v = getattr(obj, name)
        if not (isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be a positive finite number, got {v!r}")


def to_table(obj: Any) -> dict[str, Any]:
    """The dataclass as a plain dict (for writing the resolved configuration)."""
    out = {}
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        if dataclasses.is_dataclass(v):
            v = to_table(v)
        elif isinstance(v, tuple):
            v = list(v)
        if v is not None:
            out[f.name] = v
    return out


def dump_toml(tables: Mapping[str, Mapping[str, Any]]) -> str:
    """Write nested tables of scalars/lists as TOML (the subset case files use)."""

    def fmt(v: Any) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, (int, float)):
            return repr(v)
        if isinstance(v, str):
            return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
        if isinstance(v, (list, tuple)):
            return "[" + ", ".join(fmt(x) for x in v) + "]"
        raise TypeError(f"cannot write {v!r} as TOML")

    lines: list[str] = []
    for name, table in tables.items():
        lines.append(f"[{name}]")
        for k, v in table.items():
            lines.append(f"{k} = {fmt(v)}")
        lines.append("")
    return "\n".join(lines)
