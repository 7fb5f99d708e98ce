#!/bin/sh
# Whole-process benchmark of `starfix solve` on a one-hour campaign recording (5 Hz tracker,
# 20 Hz SSI2, 1 Hz NMEA; 60 windows), beside the minimal numpy + pyerfa script reducing the
# same 18 000 tracker frames (scripts/numpy_minimal.py):
# - cold, the way the acceptance check measures it: the two whole processes in turn
#   (scripts/interleave.py), so every `starfix solve` starts straight after a numpy process,
#   median of three each; then the same over RUNS rounds;
# - warm: hyperfine, each command back to back after warm-up runs;
# - the fixed cost of a run over empty recordings, a binary's and a process's start;
# - one hour against twelve (time, peak RSS from /usr/bin/time);
# - with valgrind installed, the instructions of the hour by thread
#   (scripts/thread_instructions.py), which do not move with the machine's load.
# Figures go to docs/performance.md.
#
#   scripts/bench_solve.sh [RUNS]        (default 10; needs hyperfine, python3 numpy pyerfa)
#
# The recordings are written once into target/campaign/ by the `campaign` example.
set -eu
runs=${1:-10}
root=$(cd "$(dirname "$0")/.." && pwd)
cd "$root"
cargo build --release -q -p starfix-daemon --bin starfix
cargo build --release -q -p starfix-pipeline --example campaign
bin=target/release/starfix
for h in 1 12; do
    [ -f "target/campaign/h$h/rig.toml" ] || target/release/examples/campaign "$h" "target/campaign/h$h" >/dev/null
done
# Recordings with nothing in them: what a run costs before its first event (process start,
# configuration, and the whole EOP file: without an event a run cannot tell which rows it
# needs, so it reads them all).
mkdir -p target/campaign/empty/rec
for f in tracker.bin tilt.log gps.stamped; do : > "target/campaign/empty/rec/$f"; done
cp target/campaign/h1/rig.toml target/campaign/empty/rig.toml
solve1="$bin solve --quiet --config target/campaign/h1/rig.toml"
echo "host: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ //'), load $(cut -d' ' -f1-3 /proc/loadavg)"
echo "== cold, as the check: starfix solve and numpy_minimal.py in turn, median of three"
python3 scripts/interleave.py 3 "starfix solve 1 h=$solve1" "numpy_minimal.py=python3 scripts/numpy_minimal.py"
echo "== cold, $runs rounds"
python3 scripts/interleave.py "$runs" "starfix solve 1 h=$solve1" "numpy_minimal.py=python3 scripts/numpy_minimal.py"
echo "== warm: hyperfine"
hyperfine --warmup 3 --runs "$runs" -N \
    -n "starfix solve 1 h" "$solve1" \
    -n "numpy_minimal.py" "python3 scripts/numpy_minimal.py"
echo "== the fixed cost"
python3 scripts/interleave.py "$runs" \
    "starfix solve, empty recordings=$bin solve --quiet --config target/campaign/empty/rig.toml" \
    "starfix --version=$bin --version" \
    "/bin/true=/bin/true"
echo "== threaded, --serial and the fuller numpy reduction, in turn"
python3 scripts/interleave.py "$runs" \
    "starfix solve 1 h=$solve1" \
    "starfix solve 1 h --serial=$bin solve --quiet --serial --config target/campaign/h1/rig.toml" \
    "numpy_reference.py=python3 scripts/numpy_reference.py"
echo "== one hour against twelve"
hyperfine --warmup 1 --runs "$(( (runs + 1) / 2 ))" -N \
    -n "starfix solve 1 h" "$solve1" \
    -n "starfix solve 12 h" "$bin solve --quiet --config target/campaign/h12/rig.toml"
for h in 1 12; do
    /usr/bin/time -f "peak RSS, $h h: %M KiB (%e s wall, %U s user, %S s sys)" \
        "$bin" solve --quiet --config "target/campaign/h$h/rig.toml" >/dev/null
done
if command -v valgrind >/dev/null; then
    echo "== instructions by thread (callgrind)"
    python3 scripts/thread_instructions.py "$bin" target/campaign/h1/rig.toml
fi
echo "load after: $(cut -d' ' -f1-3 /proc/loadavg)"
