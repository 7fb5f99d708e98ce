#!/usr/bin/env python3
"""The repository's shape, checked: no circle between the top-level modules of any crate, no
source file over 700 lines of non-test code, no reference outside the repository, and every
`starfix` command named in docs/ARCHITECTURE.md.

Run from anywhere: `python3 scripts/check_architecture.py`. Exit 1 with every finding listed.
"""
import pathlib
import re
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parent.parent
CRATES = ["protocols", "fusion", "pipeline", "sim", "daemon", "testkit"]
MAX_LINES = 700


def strip_tests(text: str) -> str:
    """Drop `#[cfg(test)]` items (a `mod tests { ... }` or a `mod tests;`) and comments."""
    out, i, n = [], 0, len(text)
    lines = text.split("\n")
    skip_depth = None
    pending = False
    kept = []
    for line in lines:
        s = line.strip()
        if skip_depth is not None:
            skip_depth += line.count("{") - line.count("}")
            if skip_depth <= 0:
                skip_depth = None
            continue
        if s.startswith("#[cfg(test)]"):
            pending = True
            continue
        if pending:
            if s.startswith("#["):
                continue
            pending = False
            depth = line.count("{") - line.count("}")
            if "{" in line and depth > 0:
                skip_depth = depth
            continue
        kept.append(line)
    return "\n".join(kept)


def non_test_lines(text: str) -> int:
    # Every line counts (comments and blank lines too): what a reader scrolls through.
    return len(strip_tests(text).rstrip("\n").split("\n"))


def top_module(src: pathlib.Path, file: pathlib.Path) -> str:
    rel = file.relative_to(src)
    parts = rel.parts
    if parts[0] in ("lib.rs", "main.rs") or parts[0] == "bin":
        return "<root>"
    return parts[0][:-3] if parts[0].endswith(".rs") else parts[0]


USE_RE = re.compile(r"\bcrate::([a-z_][a-z0-9_]*)")


def module_graph(crate: str):
    src = ROOT / crate / "src"
    edges = {}
    for f in sorted(src.rglob("*.rs")):
        if f.name == "tests.rs" or "tests" in f.relative_to(src).parts[:-1]:
            continue
        me = top_module(src, f)
        if me == "<root>":
            continue
        body = strip_tests(f.read_text())
        for m in USE_RE.finditer(body):
            other = m.group(1)
            if other != me and (src / f"{other}.rs").exists() or (src / other).is_dir():
                if other != me:
                    edges.setdefault(me, set()).add(other)
        # `use crate::{a, b::c}` groups
        for m in re.finditer(r"\bcrate::\{([^}]*)\}", body, re.S):
            for item in re.split(r"[,\s]+", m.group(1)):
                head = item.split("::")[0].strip()
                if head and head != me and ((src / f"{head}.rs").exists() or (src / head).is_dir()):
                    edges.setdefault(me, set()).add(head)
    return edges


def cycles(edges):
    found, state, stack = [], {}, []

    def visit(v):
        state[v] = 1
        stack.append(v)
        for w in sorted(edges.get(v, ())):
            if state.get(w) == 1:
                found.append(stack[stack.index(w):] + [w])
            elif w not in state:
                visit(w)
        stack.pop()
        state[v] = 2

    for v in sorted(edges):
        if v not in state:
            visit(v)
    return found


def repository_files():
    """The files of the repository: git's tracked and untracked-but-not-ignored files in a
    checkout (what a commit would hold, not build output or caches), else every file."""
    try:
        out = subprocess.run(
            ["git", "-C", str(ROOT), "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
            check=True, capture_output=True,
        ).stdout.decode()
        files = [ROOT / p for p in out.split("\0") if p]
    except (OSError, subprocess.CalledProcessError):
        files = [f for f in ROOT.rglob("*") if ".git" not in f.parts and "target" not in f.parts]
    return sorted(f for f in files if f.is_file())


def main() -> int:
    problems = []
    for crate in CRATES:
        if not (ROOT / crate / "src").is_dir():
            continue
        for c in cycles(module_graph(crate)):
            problems.append(f"{crate}: modules in a circle: {' -> '.join(c)}")
        for f in sorted((ROOT / crate / "src").rglob("*.rs")):
            n = non_test_lines(f.read_text())
            if n > MAX_LINES and f.name != "tests.rs":
                problems.append(f"{f.relative_to(ROOT)}: {n} non-test lines (> {MAX_LINES})")

    outside = re.compile(r"\.\./shared|/work/|/home/[a-z]|\bCONTRACT(\.md)?\b|NOTES\.md")
    for f in repository_files():
        rel = f.relative_to(ROOT)
        if rel == pathlib.Path("scripts/check_architecture.py"):
            continue
        if f.suffix in (".all", ".dat", ".bin", ".gz", ".svg", ".png", ".egm", ".cof", ".lock") or "LICENSE" in f.name:
            continue
        try:
            text = f.read_text()
        except (UnicodeDecodeError, OSError):
            continue
        for no, line in enumerate(text.split("\n"), 1):
            m = outside.search(line)
            if m:
                problems.append(f"{rel}:{no}: points outside the repository ({m.group(0)!r})")

    arch = (ROOT / "docs/ARCHITECTURE.md").read_text()
    cli = (ROOT / "daemon/src/bin/starfix.rs").read_text()
    commands = set(re.findall(r"^\s{4}([A-Z][A-Za-z]+)\s*[\({]", cli, re.M))
    for cmd in sorted(commands):
        name = re.sub(r"(?<!^)([A-Z])", r"-\1", cmd).lower()
        if f"starfix {name}" not in arch and f"`{name}`" not in arch:
            problems.append(f"docs/ARCHITECTURE.md: does not name the command `starfix {name}`")

    for p in problems:
        print(p)
    print(f"{len(problems)} problems" if problems else "architecture: no circles, no file over "
          f"{MAX_LINES} non-test lines, nothing outside the repository, every command mapped")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
