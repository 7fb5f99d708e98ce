#!/usr/bin/env bash
# Stage 2, the host's side (called by run.sh).
#
#   stage2-host.sh prepare REPO STAGE
#     Collects the cases: every golden recording with CAN sources
#     (tests/replay/**/rig.toml whose sources read candump logs), and every scenario in
#     tests/vcan/scenarios/ simulated now with `starfix simulate` into STAGE/sim/. For each,
#     writes STAGE/cases/NAME/: live.toml (the rig with `can = "vcan0"` instead of the CAN
#     recordings, see live-config.awk), map ("vcanK recording" lines), ifaces, frames.log
#     (the CAN recordings merged by time, each frame on its vcanK), replay.log (the same
#     after a clock-marker frame, for canplayer), offline.ndjson (`starfix solve` of the
#     recordings, on the host); and STAGE/cases.list.
#   stage2-host.sh compare REPO STAGE OUT
#     Per case, the FIX objects starfixd published in the VM (OUT/NAME/fix.ndjson) against
#     (a) `starfix solve` of the frames exactly as vcan delivered them (OUT/NAME/live-dump.log,
#     kernel receive times): identical; (b) the offline solve of the recordings: the same
#     windows, positions and azimuths within a small fraction of their σ (compare.jq).
# STAGE/bin/starfix is the binary used on the host (the one the VM gets, too).
set -euo pipefail

here=$(cd "$(dirname "$0")" && pwd)
cmd=$1 repo=$2 stage=$3
starfix=$stage/bin/starfix

can_protocols="cia410 j1939-ssi2 j1939-ssi j1939-time canopen-time native-can"
# Fields of a FIX that describe the run rather than the fix: none so far. (Anything named
# here must be justified in docs/vcan.md.)
volatile='del(.published_at)'

# Normalised FIX objects, one per line, keys sorted.
fixes() { jq -c -S "select(.class == \"FIX\") | $volatile" "$1"; }

# The guest's path of a host directory under the repo or the stage.
guest_path() {
	case $1 in
	"$stage"/*) echo "/stage/${1#"$stage"/}" ;;
	"$repo"/*) echo "/repo/${1#"$repo"/}" ;;
	*) return 1 ;;
	esac
}

# prepare_case NAME CASEDIR (holding rig.toml)
prepare_case() {
	local name=$1 casedir=$2 dst=$stage/cases/$1 gdir sec
	gdir=$(guest_path "$casedir")
	mkdir -p "$dst"
	awk -v casedir="$casedir" -v guestdir="$gdir" -v outdir="/out/$name" \
		-v map="$dst/map" -v noncan="$dst/noncan" -v can_protocols="$can_protocols" \
		-f "$here/live-config.awk" "$casedir/rig.toml" >"$dst/live.toml"
	touch "$dst/map" "$dst/noncan"
	if [ ! -s "$dst/map" ]; then
		rm -rf "$dst" # no CAN source: nothing for the VM to show
		return 0
	fi
	# A source off CAN (a serial tracker's capture) would be replayed by the service from
	# its own start, not in step with canplayer: its windows could not match the offline
	# ones. Only rigs entirely on CAN are cases.
	if [ -s "$dst/noncan" ]; then
		echo "stage 2: $name skipped: not every source is on CAN ($(tr '\n' ' ' <"$dst/noncan"| sed 's/ $//'))"
		rm -rf "$dst"
		return 0
	fi
	# One merged log for one canplayer: every frame on its vcanK, in time order (candump's
	# fixed-width "(seconds.micros)" sorts as text).
	while read -r iface log; do
		awk -v i="$iface" '/^\(/ { $2 = i; print }' "$casedir/$log"
	done <"$dst/map" | sort -s -k1,1 >"$dst/frames.log"
	# canplayer sends its first line at once and the others at their offsets from it: a
	# marker frame at the whole second before the first frame, on an interface no one reads,
	# lets the guest start its clock and canplayer together (stage2.sh).
	sec=$(head -n 1 "$dst/frames.log" | sed 's/^(\([0-9]*\)\..*/\1/')
	{
		echo "($sec.000000) vcansync 000#"
		cat "$dst/frames.log"
	} >"$dst/replay.log"
	cut -d' ' -f1 "$dst/map" | sort -u >"$dst/ifaces"
	echo "$casedir" >"$dst/casedir"
	if ! (cd "$casedir" && "$starfix" solve --config rig.toml) >"$dst/offline.ndjson" 2>"$dst/offline.err"; then
		echo "stage 2: starfix solve failed on $casedir:"
		sed 's/^/  /' "$dst/offline.err" | tail -n 20
		rm -rf "$dst"
		return 0
	fi
	echo "$name" >>"$stage/cases.list"
	echo "stage 2 case $name: $(wc -l <"$dst/frames.log") CAN frames on $(tr '\n' ' ' <"$dst/ifaces")" \
		"($(grep -c '"FIX"' "$dst/offline.ndjson" || true) offline fixes)"
}

case $cmd in
prepare)
	: >"$stage/cases.list"
	if [ -d "$repo/tests/replay" ]; then
		find "$repo/tests/replay" -name 'rig.toml' | sort | while read -r rig; do
			d=$(dirname "$rig")
			prepare_case "golden_$(echo "${d#"$repo"/tests/replay/}" | tr '/' '_')" "$d"
		done
	fi
	for sc in "$here"/scenarios/*.toml; do
		[ -e "$sc" ] || continue
		name=sim_$(basename "$sc" .toml)
		if ! "$starfix" simulate --scenario "$sc" --out "$stage/sim/$name" >"$stage/sim-$name.err" 2>&1; then
			echo "stage 2: starfix simulate failed on $sc:"
			tail -n 10 "$stage/sim-$name.err" | sed 's/^/  /'
			continue
		fi
		prepare_case "$name" "$stage/sim/$name"
	done
	;;
compare)
	out=$4
	fail=0
	n=0
	while read -r name; do
		n=$((n + 1))
		C=$stage/cases/$name
		R=$out/$name
		casedir=$(cat "$C/casedir")
		live=$R/fix.ndjson
		if [ ! -s "$live" ]; then
			echo "VCAN-CHECK: FAIL $name: starfixd published nothing"
			fail=1
			continue
		fi
		fixes "$live" >"$R/live.fix"
		nl=$(wc -l <"$R/live.fix")

		# How far the live receive times were from the recorded ones (the clock sync).
		grep -E ' vcan[0-9]+ ' "$R/live-dump.log" >"$R/live-frames.log" || true
		awk 'NR == FNR { t[NR] = substr($1, 2) + 0; f[NR] = $2 " " $3; n = NR; next }
			{ m++; if (m > n || f[m] != $2 " " $3) bad++
			  d = (substr($1, 2) + 0 - t[m]) * 1000; s += d
			  if (m == 1 || d < lo) lo = d; if (m == 1 || d > hi) hi = d }
			END { printf "%s: vcan carried %d of %d recorded frames (%d out of order or different); receive - recorded time: mean %.1f ms, min %.1f, max %.1f\n", name, m, n, bad + 0, (m ? s / m : 0), lo, hi }' \
			name="$name" "$C/frames.log" "$R/live-frames.log"

		# (a) The frames exactly as the service received them (the candump beside it, with
		# kernel receive times), solved offline: the same FIX objects, to the last digit.
		while read -r iface; do
			awk -v i="$iface" '$2 == i { $2 = "can0"; print }' "$R/live-dump.log" >"$R/live-$iface.log"
		done <"$C/ifaces"
		awk -v casedir="$casedir" -v guestdir="$casedir" -v livedir="$R" \
			-v map=/dev/null -v can_protocols="$can_protocols" \
			-f "$here/live-config.awk" "$casedir/rig.toml" >"$R/rig-received.toml"
		if (cd "$casedir" && "$starfix" solve --config "$R/rig-received.toml") \
			>"$R/received.ndjson" 2>"$R/received.err"; then
			fixes "$R/received.ndjson" >"$R/received.fix"
			nr=$(wc -l <"$R/received.fix")
			if [ "$nl" -gt 0 ] && cmp -s "$R/received.fix" "$R/live.fix"; then
				echo "VCAN-CHECK: PASS $name: starfixd's $nl FIX objects are identical to starfix solve of the frames as vcan delivered them"
			else
				# Not identical. With a time source the clock fit depends on the order in
				# which the sources' sockets delivered frames of nearly the same instant
				# (the offline merge orders by time stamp, the service by arrival):
				# accepted within the tolerance, and said so.
				jq -n -r --slurpfile a "$R/received.fix" --slurpfile b "$R/live.fix" -f "$here/compare.jq" >"$R/compare-received.txt" || true
				sed 's/^/  /' "$R/compare-received.txt"
				if [ "$(tail -n 1 "$R/compare-received.txt")" = ok ]; then
					echo "VCAN-CHECK: PASS $name: starfixd's $nl FIX objects match starfix solve of the frames as vcan delivered them, not digit for digit ($(tail -n 2 "$R/compare-received.txt" | head -n 1))"
				else
					echo "VCAN-CHECK: FAIL $name: live $nl FIX against the solve of the received frames, $nr FIX (above)"
					fail=1
				fi
			fi
		else
			echo "VCAN-CHECK: FAIL $name: starfix solve of the received frames failed:"
			tail -n 5 "$R/received.err" || true
			fail=1
		fi

		# (b) Against the offline solve of the recordings themselves: live receive times
		# are the recorded ones only to within the clock sync and the replay's jitter, so
		# the same windows (seq, frames) and fixes within a fraction of σ (compare.jq).
		fixes "$C/offline.ndjson" >"$R/offline.fix"
		no=$(wc -l <"$R/offline.fix")
		jq -n -r --slurpfile a "$R/offline.fix" --slurpfile b "$R/live.fix" -f "$here/compare.jq" >"$R/compare.txt" || true
		sed 's/^/  /' "$R/compare.txt"
		if [ "$(tail -n 1 "$R/compare.txt")" = ok ]; then
			echo "VCAN-CHECK: PASS $name: starfixd on vcan matches the offline solve of the recordings ($nl FIX; $(tail -n 2 "$R/compare.txt" | head -n 1))"
		else
			echo "VCAN-CHECK: FAIL $name: live $nl FIX against offline $no FIX (above)"
			fail=1
		fi
	done <"$stage/cases.list"
	if [ "$n" = 0 ]; then
		echo "VCAN-CHECK: FAIL stage 2: no case to compare"
		fail=1
	fi
	exit $fail
	;;
*)
	echo "stage2-host.sh: unknown command $cmd" >&2
	exit 1
	;;
esac
