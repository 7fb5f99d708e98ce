#!/usr/bin/env python3
"""Instructions of one `starfix solve` run, by callgrind: the load-independent measure
docs/performance.md compares commits by.

    scripts/thread_instructions.py STARFIX CONFIG [TOP]

Runs `STARFIX solve --quiet --config CONFIG` under `valgrind --tool=callgrind
--separate-threads=yes` in a scratch directory and prints, per thread, its instructions and its
TOP (default 8) costliest functions by self cost (and what a thread other than the solver
spent solving windows: valgrind runs one thread at a time, so which thread solves a window
under it is not what a real run does; compare runs by stage); then the whole run by stage, from the
inclusive costs of the stages' entry points over every thread: the windows' solves
(`WindowJob::solve`), the pipeline's handling of the events (`Pipeline::handle_input_ref`),
the EOP rows (`eop::read_rows`), and the rest (process start, reading, decoding, merging,
output): what a change of one stage moves, whichever thread runs it. Valgrind numbers threads
by slot, and a slot is reused once its thread has ended: the `eop` thread ends before `solve`
starts, so they share one file, told apart here by what ran in it.
"""

import glob
import os
import re
import subprocess
import sys
import tempfile

# What marks each thread's file, first match wins: the process's main function, the merge of
# the recordings (the reader, which also solves windows where it would wait), a window's solve
# (the solver thread, which serves a backlog).
ROLES = [
    ("main", "starfix::main"),
    ("read", "recording::merge::"),
    ("solve", "WindowJob::solve"),
]

# The stages: (name, the entry point's inclusive row).
STAGES = [
    ("solve (WindowJob::solve)", "WindowJob::solve ["),
    ("pipeline (handle_input_ref)", "Pipeline::handle_input_ref ["),
    ("EOP rows (eop::read_rows)", "eop::read_rows ["),
]


def annotate(path, inclusive):
    out = subprocess.run(
        ["callgrind_annotate", f"--inclusive={'yes' if inclusive else 'no'}", path],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    rows = []
    for line in out.splitlines():
        m = re.match(r"^\s*([\d,]+) \(\s*[\d.]+%\)\s+(.*)$", line)
        if m:
            rows.append((int(m.group(1).replace(",", "")), m.group(2)))
    return out, rows


def short(name):
    """`path/file.rs:function [object]` → `file.rs: function` (the file is where the code was
    written, the function where it was inlined into)."""
    name = re.sub(r"\s+\[[^\]]*\]$", "", name)
    path, sep, func = name.partition(":")
    if not sep or "/" not in path:
        return name[:100]
    file = "/".join(path.split("/")[-2:]) if path.endswith(".rs") else os.path.basename(path)
    return f"{file}: {func}"[:100]


def main():
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    starfix, config = os.path.abspath(sys.argv[1]), os.path.abspath(sys.argv[2])
    top = int(sys.argv[3]) if len(sys.argv) > 3 else 8
    with tempfile.TemporaryDirectory() as d:
        subprocess.run(
            ["valgrind", "--tool=callgrind", "--separate-threads=yes",
             f"--callgrind-out-file={d}/cg.out", starfix, "solve", "--quiet", "--config", config],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            check=True,
        )
        total = 0
        table = []
        stages = {}
        for path in sorted(glob.glob(f"{d}/cg.out-*")):
            text, rows = annotate(path, inclusive=True)
            if not rows:
                continue
            n = rows[0][0]
            total += n
            ran = [f for c, f in rows if c > 0]
            role = next((r for r, mark in ROLES if any(mark in f for f in ran)), "other")
            if role == "solve" and any("eop::load_from" in f for f in ran):
                role = "eop, then solve"
            elif role == "other" and any("eop::load_from" in f for f in ran):
                role = "eop"
            solved = next((c for c, f in rows if "WindowJob::solve [" in f), 0)
            if solved and "solve" not in role:
                role += f" (solving {solved / 1e6:.1f} M)"
            for name, mark in STAGES:
                # The function's own row (with its object), once per thread.
                stages[name] = stages.get(name, 0) + next((c for c, f in rows if mark in f), 0)
            _, selfrows = annotate(path, inclusive=False)
            table.append((role, n, [(c, short(f)) for c, f in selfrows[1 : top + 1]]))
    print(f"instructions, {os.path.basename(config)}: {total / 1e6:.1f} M in all")
    for role, n, rows in table:
        print(f"  {role:>26}: {n / 1e6:7.1f} M ({100 * n / total:4.1f} %)")
        for c, f in rows:
            print(f"  {'':>26}  {c / 1e6:6.2f} M  {f}")
    print("by stage:")
    rest = total - sum(stages.values())
    for name, n in list(stages.items()) + [("the rest (start, reading, decoding, output)", rest)]:
        print(f"  {name:>44}: {n / 1e6:7.1f} M ({100 * n / total:4.1f} %)")


if __name__ == "__main__":
    main()
