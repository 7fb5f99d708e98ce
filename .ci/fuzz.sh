#!/usr/bin/env bash
# Runs every cargo-fuzz target in protocols/fuzz (the decoders and the pipeline's configuration
# parser) for $1 seconds each (no sanitizer, so it
# builds on stable; see shared build notes). A crash fails CI and leaves its input in
# protocols/fuzz/artifacts/.
set -euo pipefail
cd "$(dirname "$0")/../protocols"
secs=${1:-10}
command -v cargo-fuzz >/dev/null || cargo install cargo-fuzz --locked --quiet
export RUSTC_BOOTSTRAP=1
cargo fuzz build -s none
status=0
for t in $(cargo fuzz list); do
	mkdir -p "fuzz/corpus/$t"
	log=$(mktemp)
	if cargo fuzz run -s none "$t" -- -max_total_time="$secs" >"$log" 2>&1; then
		echo "fuzz: $t ok: $(grep -E '^#[0-9]+' "$log" | tail -1)"
	else
		echo "fuzz: $t FAILED"; tail -40 "$log"; status=1
	fi
	rm -f "$log"
done
exit $status
