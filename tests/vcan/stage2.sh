# Stage 2 inside the VM, sourced by guest.sh (uses its check, S, O): for each case that
# stage2-host.sh prepared, starfixd reads vcan0… live while canplayer replays the golden
# CAN recordings onto them; then an error frame and a bus-off are injected and must show
# in the service's health. The host compares the FIX objects afterwards.

# Waits (up to 10 s) until some socket is bound to IFACE: any receive list naming it
# (starfixd filters by id and subscribes to errors, so it is not in rcvlist_all).
wait_bound() {
	i=0
	while [ $i -lt 1000 ]; do
		cat /proc/net/can/rcvlist_* 2>/dev/null | grep -q "^ *$1 " && return 0
		usleep 10000
		i=$((i + 1))
	done
	echo "nothing bound to $1 after 10 s"
	return 1
}

# The time of day to the microsecond (busybox date has no %N).
now() { adjtimex | awk '/tv_sec/ { s = $2 } /tv_usec/ { u = $2 } END { printf "%d.%06d\n", s, u }'; }

# canplayer from stdin: first a marker frame on vcansync dated now + LAT (the expected
# delay until canplayer sends it), then BODY; canplayer sends every later line at its
# offset from the marker. Sets w (the time the marker was dated from).
play() { # body, lat
	w=$(now)
	m=$(awk -v w="$w" -v l="$2" 'BEGIN { printf "%.6f", w + l }')
	{
		echo "($m) vcansync 000#"
		cat "$1"
	} | canplayer
}

export LD_LIBRARY_PATH=$S/lib
FIX_WAIT=$(cat $S/fix-wait 2>/dev/null || echo 120)
# FIX objects in an NDJSON file (0 when there is none).
nfix() { n=$(grep -c '"class":"FIX"' "$1" 2>/dev/null); echo "${n:-0}"; }
ip link set up lo
for name in $(cat $S/cases.list); do
	C=$S/cases/$name
	R=$O/$name
	mkdir -p "$R"
	echo "--- stage 2: $name ---"
	for i in $(cat "$C/ifaces"); do
		ip link show "$i" >/dev/null 2>&1 || ip link add dev "$i" type vcan
		ip link set up "$i"
	done
	ip link show vcansync >/dev/null 2>&1 || ip link add dev vcansync type vcan
	ip link set up vcansync
	# Kernel receive times should be the recording's, as the offline solve reads them from
	# the log. canplayer sends its first line (a marker frame on vcansync, stage2-host.sh)
	# at once and every other line at its offset from the marker's time stamp: so the
	# guest clock is set some seconds before the recording, and the marker is dated with
	# the time canplayer will send it. The clock never jumps while the service runs (unless
	# its start-up outlasted the margin: then once, by a few seconds).
	first=$(head -n 1 "$C/replay.log" | sed 's/^(\([0-9]*\)\..*/\1/')
	margin=20
	date -u -s "@$((first - margin))" >/dev/null
	echo "guest clock set to $(date -u -Iseconds), ${margin} s before the recording"

	$S/bin/starfixd --config "$C/live.toml" >"$R/stdout.ndjson" 2>"$R/stderr.log" &
	svc=$!
	ok=0
	for i in $(cat "$C/ifaces"); do wait_bound "$i" || ok=1; done
	check "$name: starfixd bound to $(cat "$C/ifaces" | tr '\n' ' ')" $ok
	cat /proc/net/can/rcvlist_* | grep ' vcan' | grep -v 'no entry' | sed 's/^/  rcvlist: /' | head -n 8

	# How long canplayer takes from start to its first frame (exec, socket, ~0.1-0.3 s
	# under emulation): the median of three runs with the marker alone, played exactly as
	# the recording will be.
	tail -n +2 "$C/replay.log" >/tmp/body.log
	lat=""
	for k in 1 2 3; do
		candump -L vcansync >/tmp/cal.log 2>&1 &
		cal=$!
		wait_receiver vcansync
		play /dev/null 0
		usleep 50000
		kill $cal
		wait $cal 2>/dev/null
		lat="$lat $(awk -v w="$w" '/vcansync/ { printf "%.6f\n", substr($1, 2) - w; exit }' /tmp/cal.log)"
	done
	lat=$(echo $lat | tr ' ' '\n' | sort -n | sed -n 2p)
	echo "canplayer start-up latency (median of 3): ${lat:-?} s"
	lat=${lat:-0}

	# What the bus carried, with kernel receive times and error frames (the host solves it
	# again and compares the times with the recording's).
	candump -L any,0:0,#FFFFFFFF >"$R/live-dump.log" 2>&1 &
	dump=$!
	wait_receiver any # candump on "any" is listed under device "any"
	if awk -v n="$(now)" -v f="$first" 'BEGIN { exit !(n > f - 1) }'; then
		echo "service start-up outlasted the ${margin} s margin: clock set back to $((first - 1))"
		date -u -s "@$((first - 1))" >/dev/null
	fi
	echo "the recording begins $(awk -v n="$(now)" -v f="$(sed -n '1s/^(\([0-9.]*\)).*/\1/p' /tmp/body.log)" 'BEGIN { printf "%.1f", f - n }') s from now"
	t0=$(cut -d' ' -f1 /proc/uptime)
	play /tmp/body.log "$lat"
	check "$name: canplayer replayed $(wc -l <"$C/frames.log") frames" $?
	t1=$(cut -d' ' -f1 /proc/uptime)
	echo "replay took $(awk "BEGIN { print $t1 - $t0 }") s"
	for i in $(cat "$C/ifaces"); do
		echo "  $i: rx_packets $(cat /sys/class/net/$i/statistics/rx_packets)" \
			"tx_packets $(cat /sys/class/net/$i/statistics/tx_packets)"
	done

	usleep 100000
	kill $dump
	wait $dump 2>/dev/null
	echo "candump saw $(grep -cE ' vcan[0-9]+ ' "$R/live-dump.log") frames on $(tr '\n' ' ' <"$C/ifaces")(first, last, error frames):"
	grep -E ' vcan[0-9]+ ' "$R/live-dump.log" | sed -n '1p;$p' | sed 's/^/  /'
	grep -E ' vcan[0-9]+ +20000' "$R/live-dump.log" | sed 's/^/  /'

	# vcan cannot make real error frames; a raw socket may send them and vcan loops them
	# back to every socket subscribed to errors: a controller problem, then a bus-off.
	iface=$(head -n 1 "$C/ifaces")
	cansend "$iface" 20000004#0004000000000000
	cansend "$iface" 20000040#0000000000000000
	usleep 500000

	# The fixes of the last windows may still be in the solver (a debug build under
	# emulation takes seconds per window, the first one longest): wait for as many as the
	# offline solve found, then stop the service. (SIGTERM drops a fix still being solved.)
	want=$(grep -c '"class":"FIX"' "$C/offline.ndjson")
	i=0
	while [ "$(nfix "$R/fix.ndjson")" -lt "$want" ] && [ $i -lt "$FIX_WAIT" ]; do
		sleep 1
		i=$((i + 1))
	done
	echo "$(nfix "$R/fix.ndjson") of $want FIX objects in the file log, $i s after the replay"
	# Keep the request side open a moment: busybox nc quits at EOF on stdin, which can be
	# before the service's answer arrives.
	{ printf '?DEVICES;\n'; sleep 2; } | timeout 5 nc 127.0.0.1 2949 >"$R/devices.ndjson" 2>/dev/null
	kill -TERM $svc
	i=0
	while kill -0 $svc 2>/dev/null && [ $i -lt 50 ]; do
		usleep 100000
		i=$((i + 1))
	done
	if kill -0 $svc 2>/dev/null; then
		kill -KILL $svc
		echo "starfixd did not exit within 5 s of SIGTERM"
	fi
	wait $svc
	rc=$?
	check "$name: starfixd exits 0 on SIGTERM" $rc

	echo "starfixd stderr (last lines):"
	tail -n 15 "$R/stderr.log" | sed 's/^/  /'
	echo "starfixd published $(nfix "$R/stdout.ndjson") FIX objects on stdout, $(nfix "$R/fix.ndjson") in its file log"
	[ "$(nfix "$R/fix.ndjson")" -gt 0 ]
	check "$name: starfixd published FIX objects from vcan" $?
	grep -i -q 'bus-off\|bus_off' "$R/stderr.log"
	check "$name: starfixd logged the bus-off" $?
	grep '"class":"SOURCE"' "$R/devices.ndjson" "$R/stdout.ndjson" 2>/dev/null |
		grep -q '"bus_off":[1-9]'
	check "$name: a SOURCE object reports the bus-off (can_errors.bus_off)" $?
	grep '"class":"SOURCE"' "$R/devices.ndjson" "$R/stdout.ndjson" 2>/dev/null |
		grep -q '"controller":[1-9]'
	check "$name: a SOURCE object reports the controller error" $?
	for i in $(cat "$C/ifaces"); do [ "$i" = vcan0 ] || ip link del "$i"; done
done
