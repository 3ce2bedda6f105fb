"""fix plate_friction's headers list their error messages (``E:`` lines, LAMMPS's form) exactly
as their .cpp raises them, for both engines' fixes: fix_plate_friction.h/.cpp (LIGGGHTS) and
lammps/fix_plate_friction.h/.cpp (LAMMPS). Every message of an ``error->...()`` call, or of
a call of the LAMMPS fix's own ``fix_error(FLERR, ...)`` (which prefixes the fix's name and
ID as LIGGGHTS's ``error->fix_error`` does), in the .cpp is an ``E:`` (or, for
``error->warning``, ``W:``) line of its header, and every such line is a message of the
.cpp. A message built with snprintf is compared as its format string (``%s`` kept). A call
whose first argument is not FLERR passes on a message it was given (the body of such a
helper) and has no text of its own.

Run alone as a script it prints the messages of each .cpp, one per line, in the header's form.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

import pytest

PLUGIN = Path(__file__).resolve().parents[2] / "fix_plate_friction"
CPP = PLUGIN / "fix_plate_friction.cpp"
HEADER = PLUGIN / "fix_plate_friction.h"
LAMMPS_CPP = PLUGIN / "lammps" / "fix_plate_friction.cpp"
LAMMPS_HEADER = PLUGIN / "lammps" / "fix_plate_friction.h"
#: (engine, header, .cpp)
PAIRS = [("liggghts", HEADER, CPP), ("lammps", LAMMPS_HEADER, LAMMPS_CPP)]

_TOKENS = re.compile(r'//[^\n]*|/\*.*?\*/|"(?:\\.|[^"\\\n])*"|\'(?:\\.|[^\'\\\n])*\'', re.S)
_LITERAL = re.compile(r'"(?:\\.|[^"\\])*"|\'(?:\\.|[^\'\\])*\'')
# error->fix_error/all/one/warning( or a bare fix_error( (the LAMMPS fix's member; not its
# definition FixPlateFriction::fix_error( nor a call through ->)
_CALL = re.compile(r"\berror->(fix_error|all|one|warning)\s*\(|(?<![\w:>.])(fix_error)\s*\(")
_ESCAPES = {"n": "\n", "t": "\t", '"': '"', "'": "'", "\\": "\\"}


def _strip_comments(src: str) -> str:
    """The source with comments blanked out (same length, so offsets keep their meaning)."""
    return _TOKENS.sub(lambda m: " " * len(m.group()) if m.group().startswith("/") else m.group(), src)


def _literal_text(expr: str) -> str | None:
    """The text of ``expr`` if it is one or more adjacent string literals, else None."""
    expr = expr.strip()
    parts, pos = [], 0
    for m in re.finditer(r'"((?:\\.|[^"\\])*)"', expr):
        if expr[pos:m.start()].strip():
            return None
        parts.append(re.sub(r"\\(.)", lambda e: _ESCAPES.get(e.group(1), "\\" + e.group(1)), m.group(1)))
        pos = m.end()
    return "".join(parts) if parts and not expr[pos:].strip() else None


def _arguments(code: str, open_paren: int) -> tuple[list[str], int]:
    """Top-level comma-separated arguments of the call whose '(' is at ``open_paren``."""
    depth, args, start, i = 0, [], open_paren + 1, open_paren
    while True:
        c = code[i]
        if c in "\"'":                                    # skip a literal whole
            i = _LITERAL.match(code, i).end() - 1
        elif c == "(":
            depth += 1
        elif c == ")":
            depth -= 1
            if depth == 0:
                args.append(code[start:i])
                return args, i
        elif c == "," and depth == 1:
            args.append(code[start:i])
            start = i + 1
        i += 1


def cpp_messages(path: Path = CPP) -> dict[str, list[str]]:
    """{"E": [...], "W": [...]}: the messages of the error->fix_error/all/one/warning calls."""
    code = _strip_comments(path.read_text())
    out: dict[str, list[str]] = {"E": [], "W": []}
    for m in _CALL.finditer(code):
        args, _ = _arguments(code, m.end() - 1)
        if args[0].strip() != "FLERR":
            continue                                  # forwards its caller's message
        kind = "W" if m.group(1) == "warning" else "E"
        n_before = 2 if m.group(1) == "fix_error" else 1        # FLERR (and the fix), then the message
        assert len(args) == n_before + 1, f"{path}: cannot read the message of {code[m.start():m.end() + 60]!r}"
        msg = args[-1].strip()
        text = _literal_text(msg)
        if text is None:
            assert re.fullmatch(r"\w+", msg), f"{path}: message {msg!r} is neither a literal nor a buffer"
            # the buffer's format: the last snprintf(msg, ...) before the call
            fmts = list(re.finditer(r"\bsnprintf\s*\(\s*" + msg + r"\s*,", code[:m.start()]))
            assert fmts, f"{path}: no snprintf({msg}, ...) before {code[m.start():m.end() + 40]!r}"
            fargs, _ = _arguments(code, code.index("(", fmts[-1].start()))
            text = _literal_text(fargs[2])
            assert text is not None, f"{path}: the format of snprintf({msg}, ...) is not a literal: {fargs[2]!r}"
        out[kind].append(text)
    return out


def header_messages(path: Path = HEADER) -> dict[str, list[str]]:
    """{"E": [...], "W": [...]}: the ``E:`` and ``W:`` lines of the header's message block."""
    text = path.read_text()
    start = text.index("/* ERROR/WARNING messages:")
    block = text[start:text.index("*/", start)]
    out: dict[str, list[str]] = {"E": [], "W": []}
    for line in block.splitlines():
        if line[:3] in ("E: ", "W: "):
            out[line[0]].append(line[3:])
    return out


@pytest.mark.parametrize("engine, header_path, cpp_path", PAIRS, ids=[p[0] for p in PAIRS])
def test_header_lists_exactly_the_messages_of_the_code(engine, header_path, cpp_path):
    code, header = cpp_messages(cpp_path), header_messages(header_path)
    assert code["E"], f"no error message found in {cpp_path}: the extraction is broken"
    name_h, name_cpp = header_path.relative_to(PLUGIN), cpp_path.relative_to(PLUGIN)
    for kind in ("E", "W"):
        dup = sorted({m for m in header[kind] if header[kind].count(m) > 1})
        assert not dup, f"{kind}: lines listed twice in {name_h}: {dup}"
        missing = sorted(set(code[kind]) - set(header[kind]))
        stale = sorted(set(header[kind]) - set(code[kind]))
        assert not missing and not stale, (
            f"{name_h} and {name_cpp} disagree on the {kind}: messages\n"
            f"  raised in the .cpp, not listed in the header: {missing}\n"
            f"  listed in the header, raised nowhere: {stale}")


def test_the_engines_share_their_messages():
    """The LAMMPS fix says what the LIGGGHTS fix says, less those of 'stress own' and of
    pair_style gran/heleshaw (LIGGGHTS's only), plus the one message saying so."""
    liggghts, lammps = set(cpp_messages(CPP)["E"]), set(cpp_messages(LAMMPS_CPP)["E"])
    only_liggghts, only_lammps = sorted(liggghts - lammps), sorted(lammps - liggghts)
    assert all("stress own" in m or "neighbour list" in m or "gran/heleshaw" in m
               for m in only_liggghts), only_liggghts
    assert len(only_lammps) == 1 and "'stress own' is implemented for LIGGGHTS" in only_lammps[0], only_lammps


def test_extraction_reads_literals_and_formats(tmp_path):
    """The reader itself: a literal split over lines, a snprintf buffer, a comment that
    mentions error->all( is ignored, a warning, a bare fix_error( call of the LAMMPS fix's
    helper, whose definition and forwarding error->all(file, line, ...) are no messages."""
    src = tmp_path / "x.cpp"
    src.write_text('''
  // error->all(FLERR, "not this one");
  error->fix_error(FLERR, this, "first part, "
                   "second part");
  char msg[64];
  snprintf(msg, sizeof(msg), "value '%s' (%d)", key, f(1, 2));
  if (x) error->fix_error(FLERR, this, msg);
  error->warning(FLERR, "a \\"quoted\\" word");
  fix_error(FLERR, "a bare helper");
  void FixPlateFriction::fix_error(const char *file, int line, const std::string &text)
  { error->all(file, line, std::string("Fix ") + text); }
''')
    assert cpp_messages(src) == {"E": ["first part, second part", "value '%s' (%d)", "a bare helper"],
                                 "W": ['a "quoted" word']}


if __name__ == "__main__":
    for engine, _, cpp_path in PAIRS:
        print(f"# {engine}: {cpp_path.relative_to(PLUGIN)}")
        found = cpp_messages(cpp_path)
        for kind in ("E", "W"):
            for msg in dict.fromkeys(found[kind]):
                print(f"{kind}: {msg}")
    sys.exit(0)
