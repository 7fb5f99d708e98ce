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

export LD_LIBRARY_PATH=$S/lib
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
	# the log: the clock goes to the recording's first second now (so that the service
	# starts near it), and again just before canplayer, whose first line is a marker frame
	# at exactly that second (stage2-host.sh).
	first=$(head -n 1 "$C/replay.log" | sed 's/^(\([0-9]*\)\..*/\1/')
	date -u -s "@$first" >/dev/null
	echo "guest clock set to $(date -u -Iseconds)"

	$S/bin/starfixd --config "$C/live.toml" >"$R/stdout.ndjson" 2>"$R/stderr.log" &
	svc=$!
	ok=0
	for i in $(cat "$C/ifaces"); do wait_bound "$i" || ok=1; done
	check "$name: starfixd bound to $(cat "$C/ifaces" | tr '\n' ' ')" $ok
	cat /proc/net/can/rcvlist_* | grep vcan | sed 's/^/  rcvlist: /' | head -n 8

	# What the bus carried, with kernel receive times (the host compares them with the
	# recording's). Not subscribed to errors: the injected error frames come later anyway.
	candump -L any >"$R/live-dump.log" 2>&1 &
	dump=$!
	wait_receiver any # candump on "any" is listed under device "any"
	t0=$(cut -d' ' -f1 /proc/uptime)
	date -u -s "@$first" >/dev/null && canplayer -I "$C/replay.log"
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
	echo "candump saw $(grep -c ' vcan[0-9]' "$R/live-dump.log") frames on the vcanK (first and last):"
	grep ' vcan[0-9]' "$R/live-dump.log" | sed -n '1p;$p' | sed 's/^/  /'

	# vcan cannot make real error frames; a raw socket may send them and vcan loops them
	# back to every socket subscribed to errors: a controller problem, then a bus-off.
	iface=$(head -n 1 "$C/ifaces")
	cansend "$iface" 20000004#0004000000000000
	cansend "$iface" 20000040#0000000000000000
	usleep 500000
	printf '?DEVICES;\n' | timeout 3 nc 127.0.0.1 2949 >"$R/devices.ndjson" 2>/dev/null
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
	nfix=$(grep -c '"class":"FIX"' "$R/stdout.ndjson")
	echo "starfixd published $nfix FIX objects on stdout"
	[ "$nfix" -gt 0 ]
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
