#!/usr/bin/env python3
"""Code size of one or more checkouts: lines per file and the long Rust functions.

    python scripts/code_size.py DIR [DIR ...] [--json OUT] [--long N]

For each checkout DIR it prints

- the lines of every Rust source file under ``DIR/rust`` (``*.rs``, ``target/`` left out) and of
  every Python file in ``DIR/lightzero_adapter`` and any other top-level Python package (a
  top-level folder with an ``__init__.py``), largest first;
- every Rust ``fn`` longer than ``--long`` lines (default 60), longest first: its name (with the
  ``mod``, ``impl`` or ``trait`` it stands in, e.g. ``tests::roundtrip``, ``Mppi::plan``), file,
  first line and length, counted from the ``fn`` line to its closing brace. The braces are found
  on the text with its comments (``//``, nested ``/* */``), strings (``"..."``, ``b"..."``, raw
  ``r#"..."#``, ``br``/``cr``) and character literals blanked out (lifetimes kept apart from
  characters); a brace inside a macro's input counts like any other;
- totals: files and lines per language, Rust ``fn``s with a body and how many are long.

Lines are physical lines (blank and comment lines included), as ``wc -l`` counts them.
``--json OUT`` writes the same as JSON: ``{DIR: {"rust_files": [{"path", "lines"}], "python_files":
[...], "long_fns": [{"name", "file", "line", "lines"}], "totals": {...}}}``.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path
from typing import Any

_CHAR = re.compile(r"'(?:\\(?:u\{[0-9a-fA-F]{1,6}\}|x[0-9a-fA-F]{2}|.)|[^\\'\n])'")
_RAW = re.compile(r'[bc]?r(#*)"')
_IDENT = re.compile(r"[A-Za-z0-9_]")


def blank_literals(src: str) -> str:
    """``src`` with comments, strings and character literals turned into spaces (newlines kept)."""
    out: list[str] = []
    i, n = 0, len(src)

    def blank(j: int) -> None:  # src[i:j] as spaces and newlines
        out.append("".join(c if c == "\n" else " " for c in src[i:j]))

    while i < n:
        c = src[i]
        prev_ident = i > 0 and _IDENT.match(src[i - 1]) is not None
        if src.startswith("//", i):
            j = src.find("\n", i)
            j = n if j < 0 else j
        elif src.startswith("/*", i):
            depth, j = 1, i + 2
            while j < n and depth:
                if src.startswith("/*", j):
                    depth, j = depth + 1, j + 2
                elif src.startswith("*/", j):
                    depth, j = depth - 1, j + 2
                else:
                    j += 1
        elif not prev_ident and (m := _RAW.match(src, i)):
            end = src.find('"' + m.group(1), m.end())
            j = n if end < 0 else end + 1 + len(m.group(1))
        elif c == '"' or (not prev_ident and c in "bc" and src.startswith('"', i + 1)):
            j = src.index('"', i) + 1
            while j < n and src[j] != '"':
                j += 2 if src[j] == "\\" else 1
            j = min(j + 1, n)
        elif c == "'" or (not prev_ident and c == "b" and src.startswith("'", i + 1)):
            m = _CHAR.match(src, i + (c == "b"))
            if not m:  # a lifetime or a label
                out.append(c)
                i += 1
                continue
            j = m.end()
        else:
            out.append(c)
            i += 1
            continue
        blank(j)
        i = j
    return "".join(out)


def _match_brace(text: str, open_at: int) -> int:
    """The index of the brace that closes the one at ``open_at`` (the end of the text if none)."""
    depth = 0
    for j in range(open_at, len(text)):
        if text[j] == "{":
            depth += 1
        elif text[j] == "}":
            depth -= 1
            if depth == 0:
                return j
    return len(text) - 1


def _body_start(text: str, start: int) -> int | None:
    """The ``{`` that opens the item whose header starts at ``start``; None when a ``;`` ends it first."""
    depth = 0
    for j in range(start, len(text)):
        ch = text[j]
        if ch in "([":
            depth += 1
        elif ch in ")]":
            depth -= 1
        elif depth == 0 and ch == ";":
            return None
        elif depth == 0 and ch == "{":
            return j
    return None


def _strip_generics(s: str) -> str:
    """``s`` with its ``<...>`` groups removed (``->`` kept out of the count)."""
    out, depth = [], 0
    s = s.replace("->", "  ")
    for ch in s:
        if ch == "<":
            depth += 1
        elif ch == ">":
            depth = max(0, depth - 1)
        elif depth == 0:
            out.append(ch)
    return "".join(out)


_IMPL = re.compile(r"^[ \t]*(?:unsafe[ \t]+)?impl\b", re.M)
_NAMED = re.compile(r"^[ \t]*(?:pub(?:\([^)]*\))?[ \t]+)?(?:unsafe[ \t]+)?(trait|mod)[ \t]+([A-Za-z_]\w*)", re.M)
_FN = re.compile(r"\bfn\s+(?:r#)?([A-Za-z_]\w*)")


def _impl_name(header: str) -> str:
    h = _strip_generics(header[len("impl"):] if header.startswith("impl") else header)
    h = re.split(r"\bwhere\b", h)[0]
    if re.search(r"\bfor\b", h):
        h = re.split(r"\bfor\b", h)[-1]
    m = re.search(r"[A-Za-z_][\w:]*", h.replace("dyn ", " ").replace("&", " ").replace("mut ", " "))
    return m.group(0).split("::")[-1] if m else "?"


def rust_functions(src: str) -> list[dict[str, Any]]:
    """Every ``fn`` with a body in a Rust source: ``{"name", "line", "lines"}``."""
    text = blank_literals(src)
    line_at = [0] * (len(text) + 1)
    ln = 1
    for k, ch in enumerate(text):
        line_at[k] = ln
        ln += ch == "\n"
    line_at[len(text)] = ln
    scopes: list[tuple[int, int, str]] = []  # (open brace, close brace, name)
    for m in _IMPL.finditer(text):
        at = m.start() + m.group(0).index("impl")
        body = _body_start(text, at)
        if body is not None:
            scopes.append((body, _match_brace(text, body), _impl_name(" ".join(text[at:body].split()))))
    for m in _NAMED.finditer(text):
        body = _body_start(text, m.end())
        if body is not None:
            scopes.append((body, _match_brace(text, body), m.group(2)))
    fns = []
    for m in _FN.finditer(text):
        body = _body_start(text, m.end())
        if body is None:
            continue
        end = _match_brace(text, body)
        outer = sorted((s for s in scopes if s[0] < m.start() < s[1]), key=lambda s: s[0])
        fns.append({"name": "::".join([s[2] for s in outer] + [m.group(1)]), "line": line_at[m.start()],
                    "lines": line_at[end] - line_at[m.start()] + 1})
    return fns


def _lines(path: Path) -> int:
    data = path.read_bytes()
    return data.count(b"\n") + (1 if data and not data.endswith(b"\n") else 0)


def measure(root: Path, long: int) -> dict[str, Any]:
    """The sizes of one checkout (see the module docs)."""
    rust = sorted(p for p in (root / "rust").rglob("*.rs") if "target" not in p.relative_to(root).parts)
    packages = sorted(p.parent for p in root.glob("*/__init__.py"))
    python = sorted(p for pkg in packages for p in pkg.rglob("*.py"))
    rust_files = [{"path": str(p.relative_to(root)), "lines": _lines(p)} for p in rust]
    python_files = [{"path": str(p.relative_to(root)), "lines": _lines(p)} for p in python]
    all_fns = [dict(f, file=str(p.relative_to(root))) for p in rust
               for f in rust_functions(p.read_text(encoding="utf-8", errors="replace"))]
    long_fns = sorted((f for f in all_fns if f["lines"] > long), key=lambda f: (-f["lines"], f["file"], f["line"]))
    for files in (rust_files, python_files):
        files.sort(key=lambda f: (-f["lines"], f["path"]))
    return {
        "rust_files": rust_files, "python_files": python_files,
        "python_packages": [str(p.relative_to(root)) for p in packages], "long_fns": long_fns,
        "totals": {"rust_files": len(rust_files), "rust_lines": sum(f["lines"] for f in rust_files),
                   "python_files": len(python_files), "python_lines": sum(f["lines"] for f in python_files),
                   "rust_fns": len(all_fns), "long_fns": len(long_fns), "long_fn_lines": sum(f["lines"] for f in long_fns),
                   "long": long},
    }


def report(root: str, m: dict[str, Any]) -> str:
    t = m["totals"]
    out = [f"== {root} =="]
    out.append(f"Rust files under rust/ ({t['rust_files']} files, {t['rust_lines']} lines):")
    out += [f"  {f['lines']:6d}  {f['path']}" for f in m["rust_files"]]
    out.append(f"Python files in {', '.join(m['python_packages']) or '(no package)'} "
               f"({t['python_files']} files, {t['python_lines']} lines):")
    out += [f"  {f['lines']:6d}  {f['path']}" for f in m["python_files"]]
    out.append(f"Rust fns longer than {t['long']} lines ({t['long_fns']} of {t['rust_fns']} fns, {t['long_fn_lines']} lines):")
    out += [f"  {f['lines']:6d}  {f['name']}  {f['file']}:{f['line']}" for f in m["long_fns"]]
    out.append(f"totals: Rust {t['rust_files']} files, {t['rust_lines']} lines, {t['rust_fns']} fns, "
               f"{t['long_fns']} longer than {t['long']} lines; Python {t['python_files']} files, {t['python_lines']} lines")
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="code_size.py", description=__doc__.split("\n\n")[0],
                                 epilog="See the module docstring (this file's head) for what is counted and how.")
    ap.add_argument("dirs", nargs="+", metavar="DIR", help="a checkout (its rust/ and its Python packages)")
    ap.add_argument("--json", metavar="OUT", help="also write the numbers as JSON to OUT")
    ap.add_argument("--long", type=int, default=60, help="list the Rust fns longer than this many lines (default 60)")
    args = ap.parse_args(argv)
    result = {}
    for d in args.dirs:
        root = Path(d)
        if not root.is_dir():
            print(f"code_size.py: {d} is not a folder", file=sys.stderr)
            return 2
        result[d] = measure(root, args.long)
        print(report(d, result[d]))
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
