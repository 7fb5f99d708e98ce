#!/usr/bin/env python3
"""Whole-process timing of two or more commands, run in turn round after round (A B A B …),
so that a change of load on a shared machine falls on every side alike; hyperfine runs all
of A, then all of B. Prints per command the median and minimum wall time, the median CPU
time (user + sys, from the children's rusage), and the ratio of each median to the first
command's. Used by scripts/bench_solve.sh for the ratio of `starfix solve` to
numpy_minimal.py.

    scripts/interleave.py ROUNDS NAME=CMD [NAME=CMD ...]

CMD is split like a shell word list (shlex); its stdout and stderr are discarded.
"""

import os
import resource
import shlex
import statistics
import subprocess
import sys
import time


def run(argv):
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu


def main():
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    rounds = int(sys.argv[1])
    cmds = []
    for spec in sys.argv[2:]:
        name, _, cmd = spec.partition("=")
        if not cmd:
            sys.exit(f"not NAME=CMD: {spec!r}")
        cmds.append((name, shlex.split(cmd)))
    for _, argv in cmds:  # warm-up: page cache, dynamic loader
        run(argv)
    results = {name: [] for name, _ in cmds}
    for _ in range(rounds):
        for name, argv in cmds:
            results[name].append(run(argv))
    load = open("/proc/loadavg").read().split()[:3]
    print(f"{rounds} rounds, {os.cpu_count()} cores, load after {' '.join(load)}")
    base_wall = base_cpu = None
    for name, _ in cmds:
        walls = [w for w, _ in results[name]]
        cpus = [c for _, c in results[name]]
        mw, mc = statistics.median(walls), statistics.median(cpus)
        if base_wall is None:
            base_wall, base_cpu = mw, mc
        print(
            f"{name:>22}: wall median {mw * 1e3:9.1f} ms (min {min(walls) * 1e3:9.1f}), "
            f"CPU median {mc * 1e3:9.1f} ms; "
            f"{mw / base_wall:7.2f}x wall, {mc / base_cpu:7.2f}x CPU of {cmds[0][0]}"
        )


if __name__ == "__main__":
    main()
