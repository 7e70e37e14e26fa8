"""A small mutation pass: does the test suite notice when the code is wrong?

Each mutant changes one operator token of one source file (``>=`` -> ``>``, ``<`` -> ``<=``,
``==`` -> ``!=``, ``+`` -> ``-``, ``*`` -> ``/``, ``and`` -> ``or``, ``True`` -> ``False``,
...; strings, comments and docstrings are never touched), in a copy of the repository, and
runs a targeted test subset there; the mutant is *killed* when the tests fail (or time out)
and *survives* when they pass. Prints the score and every survivor (file, line, change).

Usage (from the repository root; a few minutes per 50 mutants)::

    .venv/bin/python benchmarks/mutate.py --sample 60 --seed 1 \\
        --files src/imac/layers.py src/imac/classes.py --tests tests/test_classes.py

(mutmut's own runner needs its copy of the tree and a full rebuild of the numba cache per
run on this project; this script copies the tree once and reuses one warm cache.)
"""

from __future__ import annotations

import argparse
import io
import random
import shutil
import subprocess
import sys
import tempfile
import tokenize
from pathlib import Path

SWAPS = {">=": ">", ">": ">=", "<=": "<", "<": "<=", "==": "!=", "!=": "==", "+": "-",
         "-": "+", "*": "/", "/": "*", "//": "/", "and": "or", "or": "and", "True": "False",
         "False": "True", "min": "max", "max": "min"}
_NOT_AFTER = {"(", ",", "[", "=", "**", "*", "{", ":", "->", "lambda", "return"}


def mutants(path: Path) -> list[tuple[int, int, str, str]]:
    """``(line, col, old, new)`` of every token of ``path`` that has a swap."""
    out = []
    prev = ""
    text = path.read_text()
    in_annotation = False
    for tok in tokenize.generate_tokens(io.StringIO(text).readline):
        s = tok.string
        if tok.type == tokenize.OP and s == "->":
            in_annotation = True
        if tok.type == tokenize.OP and s == ":" and in_annotation:
            in_annotation = False
        if tok.type in (tokenize.OP, tokenize.NAME) and s in SWAPS and not in_annotation:
            unary = s in ("-", "+", "*") and prev in _NOT_AFTER
            if not unary:
                out.append((tok.start[0], tok.start[1], s, SWAPS[s]))
        if tok.type not in (tokenize.NL, tokenize.NEWLINE, tokenize.COMMENT):
            prev = s
    return out


def apply(text: str, line: int, col: int, old: str, new: str) -> str:
    lines = text.splitlines(keepends=True)
    src = lines[line - 1]
    assert src[col:col + len(old)] == old, (line, col, old)
    lines[line - 1] = src[:col] + new + src[col + len(old):]
    return "".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--files", nargs="+", required=True)
    ap.add_argument("--tests", nargs="+", required=True)
    ap.add_argument("--sample", type=int, default=0, help="mutants to draw (0: all)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--timeout", type=float, default=300.0)
    ap.add_argument("--work", help="a folder to copy the tree into and keep (default: temp)")
    args = ap.parse_args()
    root = Path.cwd()
    # --work: reuse a copy (and its warm numba cache: copies keep the files' times)
    work = Path(args.work) if args.work else Path(tempfile.mkdtemp(prefix="imac-mutate-"))
    for name in ("src", "tests", "README.md", "pyproject.toml", "docs"):
        p = root / name
        if p.is_dir():
            shutil.copytree(p, work / name, dirs_exist_ok=True)
        else:
            shutil.copy2(p, work / name)
    env = {"PYTHONPATH": str(work / "src"), "PATH": "/usr/bin:/bin", "HOME": str(work)}
    cmd = [sys.executable, "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider",
           "-p", "no:xdist", *args.tests]
    base = subprocess.run(cmd, check=False, cwd=work, env=env, capture_output=True,
                          text=True, timeout=args.timeout * 3)
    if base.returncode != 0:
        sys.exit("the tests fail without a mutant:\n" + base.stdout[-2000:])
    todo = [(f, *m) for f in args.files for m in mutants(root / f)]
    if args.sample and args.sample < len(todo):
        todo = random.Random(args.seed).sample(todo, args.sample)
    killed = 0
    survivors = []
    for f, line, col, old, new in todo:
        target = work / f
        original = target.read_text()
        target.write_text(apply(original, line, col, old, new))
        try:
            r = subprocess.run(cmd, check=False, cwd=work, env=env, capture_output=True,
                               text=True, timeout=args.timeout)
            dead = r.returncode != 0
        except subprocess.TimeoutExpired:
            dead = True
        finally:
            target.write_text(original)
        killed += dead
        if not dead:
            code = original.splitlines()[line - 1].strip()
            survivors.append(f"{f}:{line}: {old!r} -> {new!r}   {code}")
        print(f"{'killed ' if dead else 'SURVIVED'} {f}:{line} {old} -> {new}", flush=True)
    n = len(todo)
    print(f"\nscore: {killed}/{n} killed ({100.0 * killed / max(n, 1):.0f} %)")
    for s in survivors:
        print("survivor:", s)
    if not args.work:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
