#!/usr/bin/env bash
# Stage 2, the host's side (called by run.sh).
#
#   stage2-host.sh prepare REPO STAGE STARFIX
#     Finds the golden CAN recordings (tests/replay/**/rig.toml whose sources include CAN
#     protocols reading candump logs), and for each case writes STAGE/cases/NAME/:
#     live.toml (the rig with `can = "vcanK"` instead of the CAN recordings, see
#     live-config.awk), ifaces (vcanK per line), frames.log (the CAN recordings merged by
#     time, each frame on its vcanK), replay.log (the same after a clock-marker frame, for
#     canplayer), offline.ndjson (`starfix solve` of the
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
		done <"$dst/map" | sort -s -k1,1 >"$dst/frames.log"
		# canplayer sends the first line at once and the rest at their offsets from it: a
		# marker frame at the whole second before the first frame, on an interface no one
		# reads, lets the guest start its clock at that second and canplayer together.
		sec=$(head -n 1 "$dst/frames.log" | sed 's/^(\([0-9]*\)\..*/\1/')
		{ echo "($sec.000000) vcansync 000#"; cat "$dst/frames.log"; } >"$dst/replay.log"
		cut -d' ' -f1 "$dst/map" >"$dst/ifaces"
		echo "$casedir" >"$dst/casedir"
		if ! (cd "$casedir" && "$starfix" solve --config rig.toml) >"$dst/offline.ndjson" 2>"$dst/offline.err"; then
			echo "stage 2: starfix solve failed on $rel:"
			sed 's/^/  /' "$dst/offline.err" | tail -n 20
			rm -rf "$dst"
			continue
		fi
		echo "$name" >>"$stage/cases.list"
		echo "stage 2 case $name: $(wc -l <"$dst/frames.log") CAN frames on $(tr '\n' ' ' <"$dst/ifaces")" \
			"($(grep -c '"FIX"' "$dst/offline.ndjson" || true) offline fixes)"
	done
	;;
compare)
	out=$4
	starfix=$stage/bin/starfix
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
		# How far the live receive times were from the recorded ones (the clock sync).
		if [ -s "$out/$name/live-dump.log" ]; then
			grep ' vcan[0-9]' "$out/$name/live-dump.log" >"$out/$name/live-frames.log" || true
			awk 'NR == FNR { t[NR] = substr($1, 2) + 0; f[NR] = $2 " " $3; n = NR; next }
				{ m++; if (m > n || f[m] != $2 " " $3) bad++
				  d = (substr($1, 2) + 0 - t[m]) * 1000; s += d
				  if (m == 1 || d < lo) lo = d; if (m == 1 || d > hi) hi = d }
				END { printf "%s: vcan carried %d of %d recorded frames (%d out of order or different); receive - recorded time: mean %.2f ms, min %.2f, max %.2f\n", name, m, n, bad, (m ? s / m : 0), lo, hi }' \
				name="$name" "$stage/cases/$name/frames.log" "$out/$name/live-frames.log"
		fi
		fixes "$live" >"$out/$name/live.fix"
		nl=$(wc -l <"$out/$name/live.fix")

		# (a) The frames exactly as the service received them (kernel times from the
		# candump beside it), solved offline: the same FIX objects, to the last digit.
		C=$stage/cases/$name
		R=$out/$name
		while read -r iface log; do
			orig=$(grep -m1 '^(' "$(cat "$C/casedir")/$log" 2>/dev/null | awk '{ print $2 }')
			awk -v i="$iface" -v o="$orig" '$2 == i { $2 = o; print }' "$R/live-dump.log" >"$R/live-$iface.log"
		done <"$C/map"
		awk -v casedir="$(cat "$C/casedir")" -v guestdir="$(cat "$C/casedir")" -v livedir="$R" \
			-v map=/dev/null -v can_protocols="$can_protocols" \
			-f "$here/live-config.awk" "$(cat "$C/casedir")/rig.toml" >"$R/rig-received.toml"
		if (cd "$(cat "$C/casedir")" && "$starfix" solve --config "$R/rig-received.toml") \
			>"$R/received.ndjson" 2>"$R/received.err"; then
			fixes "$R/received.ndjson" >"$R/received.fix"
			nr=$(wc -l <"$R/received.fix")
			if [ "$nl" -gt 0 ] && cmp -s "$R/received.fix" "$R/live.fix"; then
				echo "VCAN-CHECK: PASS $name: starfixd's $nl FIX objects = starfix solve of the frames as vcan delivered them"
			else
				echo "VCAN-CHECK: FAIL $name: live $nl FIX, solve of the received frames $nr FIX; first differences:"
				diff "$R/received.fix" "$R/live.fix" | head -n 10 | cut -c1-400 || true
				fail=1
			fi
		else
			echo "VCAN-CHECK: FAIL $name: starfix solve of the received frames failed:"
			tail -n 5 "$R/received.err" || true
			fail=1
		fi

		# (b) Against the offline solve of the golden recordings themselves.
		fixes "$C/offline.ndjson" >"$R/offline.fix"
		no=$(wc -l <"$R/offline.fix")
		if [ "$nl" -gt 0 ] && cmp -s "$R/offline.fix" "$R/live.fix"; then
			echo "VCAN-CHECK: PASS $name: starfixd on vcan published the $nl FIX objects of the offline solve of the golden recordings"
		else
			echo "VCAN-CHECK: FAIL $name: live $nl FIX, offline (golden recordings) $no FIX; first differences:"
			diff "$R/offline.fix" "$R/live.fix" | head -n 10 | cut -c1-400 || true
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
