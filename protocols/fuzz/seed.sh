#!/bin/sh
# Seeds each fuzz target's corpus from the golden captures in protocols/src/*/testdata.
set -eu
cd "$(dirname "$0")"
for t in sagitta native jsonl nivel jewell nmea stamped; do
  mkdir -p "corpus/$t"
  cp ../src/"$t"/testdata/* "corpus/$t/"
done
mkdir -p corpus/native_can
# One complete classic set record per seed is rebuilt by the fuzzer quickly; start from the
# serial payload bytes.
cp ../src/native/testdata/solution.bin corpus/native_can/

# The configuration parser: the example configuration and the golden rigs.
mkdir -p corpus/config
cp ../../systemd/rig.toml corpus/config/
for f in ../../tests/replay/*/rig.toml; do cp "$f" "corpus/config/$(basename "$(dirname "$f")").toml"; done
