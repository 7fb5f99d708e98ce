#!/usr/bin/env bash
# Stage 2, the host's side (called by run.sh).
#
#   stage2-host.sh prepare REPO STAGE STARFIX
#     Finds the golden CAN recordings (tests/replay/**/rig.toml whose sources include CAN
#     protocols reading candump logs), and for each case writes STAGE/cases/NAME/:
#     live.toml (the rig with `can = "vcanK"` instead of the CAN recordings, see
#     live-config.awk), ifaces (vcanK per line), replay.log (the CAN recordings merged by
#     time, each on its vcanK, for canplayer), offline.ndjson (`starfix solve` of the
#     golden rig on the host), and STAGE/cases.list.
#   stage2-host.sh compare REPO STAGE OUT
#     For each case: the FIX objects starfixd published in the VM (OUT/NAME/fix.ndjson)
#     must equal the offline ones, volatile fields filtered; prints VCAN-CHECK lines.
set -euo pipefail

here=$(cd "$(dirname "$0")" && pwd)
cmd=$1 repo=$2 stage=$3

can_protocols="cia410 j1939-ssi2 j1939-ssi j1939-time canopen-time"
# Fields that legitimately differ between a live run and the offline solve: none of the
# FIX's numbers should. (A field named here must be justified in docs/vcan.md.)
volatile='del(.received, .latency_ms, .published)'

# Normalised FIX objects, one per line, keys sorted.
fixes() { jq -c -S "select(.class == \"FIX\") | $volatile" "$1"; }

case $cmd in
prepare)
	starfix=$4
	: >"$stage/cases.list"
	[ -d "$repo/tests/replay" ] || {
		echo "stage 2: no tests/replay/ (golden recordings) yet"
		exit 0
	}
	find "$repo/tests/replay" -name 'rig.toml' | sort | while read -r rig; do
		casedir=$(dirname "$rig")
		rel=${casedir#"$repo"/}
		name=$(echo "$rel" | sed 's|^tests/replay/||; s|/|_|g')
		dst=$stage/cases/$name
		mkdir -p "$dst"
		awk -v casedir="$casedir" -v guestdir="/repo/$rel" -v outdir="/out/$name" \
			-v map="$dst/map" -v can_protocols="$can_protocols" \
			-f "$here/live-config.awk" "$rig" >"$dst/live.toml"
		touch "$dst/map"
		if [ ! -s "$dst/map" ]; then
			rm -rf "$dst" # no CAN source: nothing for the VM to show
			continue
		fi
		# One merged log for one canplayer: every frame on its vcanK, in time order
		# (candump's fixed-width "(seconds.micros)" sorts as text).
		while read -r iface log; do
			awk -v i="$iface" '/^\(/ { $2 = i; print }' "$casedir/$log"
		done <"$dst/map" | sort -s -k1,1 >"$dst/replay.log"
		cut -d' ' -f1 "$dst/map" >"$dst/ifaces"
		if ! (cd "$casedir" && "$starfix" solve --config rig.toml) >"$dst/offline.ndjson" 2>"$dst/offline.err"; then
			echo "stage 2: starfix solve failed on $rel:"
			sed 's/^/  /' "$dst/offline.err" | tail -n 20
			rm -rf "$dst"
			continue
		fi
		echo "$name" >>"$stage/cases.list"
		echo "stage 2 case $name: $(wc -l <"$dst/replay.log") CAN frames on $(tr '\n' ' ' <"$dst/ifaces")" \
			"($(grep -c '"FIX"' "$dst/offline.ndjson" || true) offline fixes)"
	done
	;;
compare)
	out=$4
	fail=0
	n=0
	while read -r name; do
		n=$((n + 1))
		live=$out/$name/fix.ndjson
		[ -s "$live" ] || live=$out/$name/stdout.ndjson
		if [ ! -s "$live" ]; then
			echo "VCAN-CHECK: FAIL $name: starfixd published nothing"
			fail=1
			continue
		fi
		fixes "$stage/cases/$name/offline.ndjson" >"$out/$name/offline.fix"
		fixes "$live" >"$out/$name/live.fix"
		nl=$(wc -l <"$out/$name/live.fix")
		no=$(wc -l <"$out/$name/offline.fix")
		if [ "$nl" -gt 0 ] && cmp -s "$out/$name/offline.fix" "$out/$name/live.fix"; then
			echo "VCAN-CHECK: PASS $name: starfixd on vcan published the $nl FIX objects of the offline solve"
		else
			echo "VCAN-CHECK: FAIL $name: live $nl FIX, offline $no FIX; first differences:"
			diff "$out/$name/offline.fix" "$out/$name/live.fix" | head -n 10 | cut -c1-400
			fail=1
		fi
	done <"$stage/cases.list"
	if [ "$n" = 0 ]; then
		echo "VCAN-CHECK: FAIL stage 2: no golden CAN case to compare"
		fail=1
	fi
	exit $fail
	;;
*)
	echo "stage2-host.sh: unknown command $cmd" >&2
	exit 1
	;;
esac
