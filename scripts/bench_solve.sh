#!/bin/sh
# Whole-process benchmark of `starfix solve`: one-hour and twelve-hour campaign
# recordings (5 Hz tracker, 20 Hz SSI2, 1 Hz NMEA; 60 windows per hour), timed with
# scripts/interleave.py (in turn, round after round) and hyperfine in one run beside the
# numpy + pyerfa baselines, the fixed cost of a run over empty recordings, and the peak RSS
# of each length from /usr/bin/time.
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
echo "host: $(nproc) cores, load $(cut -d' ' -f1-3 /proc/loadavg)"
# The ratio alone (starfix solve against numpy_minimal.py): the pair, in turn.
python3 scripts/interleave.py "$runs" \
    "starfix solve 1 h=$bin solve --quiet --config target/campaign/h1/rig.toml" \
    "numpy_minimal.py=python3 scripts/numpy_minimal.py"
# The fixed cost: empty recordings, the binary's start, a process's start.
python3 scripts/interleave.py "$runs" \
    "starfix solve, empty recordings=$bin solve --quiet --config target/campaign/empty/rig.toml" \
    "starfix --version=$bin --version" \
    "/bin/true=/bin/true"
# The ratio: the commands in turn, round after round, so load drift falls on both sides.
python3 scripts/interleave.py "$runs" \
    "starfix solve 1 h=$bin solve --quiet --config target/campaign/h1/rig.toml" \
    "starfix solve 1 h --serial=$bin solve --quiet --serial --config target/campaign/h1/rig.toml" \
    "numpy_minimal.py=python3 scripts/numpy_minimal.py" \
    "numpy_reference.py=python3 scripts/numpy_reference.py"
hyperfine --warmup 2 --runs "$runs" -N \
    -n "starfix solve 1 h" "$bin solve --quiet --config target/campaign/h1/rig.toml" \
    -n "starfix solve 1 h --serial" "$bin solve --quiet --serial --config target/campaign/h1/rig.toml" \
    -n "numpy_minimal.py" "python3 scripts/numpy_minimal.py" \
    -n "numpy_reference.py" "python3 scripts/numpy_reference.py"
hyperfine --warmup 1 --runs "$(( (runs + 1) / 2 ))" -N \
    -n "starfix solve 1 h" "$bin solve --quiet --config target/campaign/h1/rig.toml" \
    -n "starfix solve 12 h" "$bin solve --quiet --config target/campaign/h12/rig.toml"
for h in 1 12; do
    /usr/bin/time -f "peak RSS, $h h: %M KiB (%e s wall, %U s user, %S s sys)" \
        "$bin" solve --quiet --config "target/campaign/h$h/rig.toml" >/dev/null
done
echo "load after: $(cut -d' ' -f1-3 /proc/loadavg)"
