#!/bin/sh
# The test inside the VM (busybox sh; run by /init from the stage share). Brings up vcan0
# on the kernel's real SocketCAN stack and checks that candump sees what cansend and
# canplayer put on it; then, when the host staged starfixd (stage 2), runs the service on
# vcan0 while canplayer replays the golden recordings (stage2.sh).
# Prints `VCAN-CHECK: PASS|FAIL name` per check; exits non-zero when any failed.
set -u
S=/stage
O=/out
failed=0

check() { # name, status
	if [ "$2" -eq 0 ]; then echo "VCAN-CHECK: PASS $1"; else
		echo "VCAN-CHECK: FAIL $1"
		failed=1
	fi
}

# Waits (up to 5 s) until a socket receives everything on IFACE: /proc/net/can/rcvlist_all
# lists the receivers with an all-pass filter, per device.
wait_receiver() {
	i=0
	while [ $i -lt 500 ]; do
		grep -q "^ *$1 " /proc/net/can/rcvlist_all 2>/dev/null && return 0
		usleep 10000
		i=$((i + 1))
	done
	echo "no receiver on $1 after 5 s"
	return 1
}

# The frames of a candump -l/-L log, without timestamps or interface: `ID#DATA` per line.
frames_of() { grep '^(' "$1" | awk '{ print $3 }'; }

modprobe can && modprobe can_raw && modprobe vcan
check "modprobe can can_raw vcan" $?
ip link add dev vcan0 type vcan && ip link set up vcan0
check "ip link add dev vcan0 type vcan; up" $?
# busybox ip shows no link kind: the ARP type says it (280 = ARPHRD_CAN).
ip link show vcan0
echo "vcan0: type $(cat /sys/class/net/vcan0/type) (280 = ARPHRD_CAN), $(cat /sys/class/net/vcan0/operstate)"

# --- candump sees cansend -------------------------------------------------------------
# Filter 0:0 passes every frame; #FFFFFFFF also subscribes to every error class.
candump -L vcan0,0:0,#FFFFFFFF >/tmp/dump-send.log 2>&1 &
dump=$!
wait_receiver vcan0
cat >/tmp/sent.txt <<'EOF'
123#DEADBEEF
0CF029E2#00C07D00A07C1100
456#R
20000040#0000000000000000
EOF
while read -r f; do cansend vcan0 "$f" || echo "cansend $f failed"; done </tmp/sent.txt
usleep 200000
kill $dump
wait $dump 2>/dev/null
echo "--- candump -L vcan0 (frames sent by cansend) ---"
cat /tmp/dump-send.log
frames_of /tmp/dump-send.log >/tmp/got-send.txt
cmp -s /tmp/sent.txt /tmp/got-send.txt
check "candump sees the frames cansend sent (incl. an error frame, bus-off)" $?

# --- candump sees canplayer -----------------------------------------------------------
candump -L vcan0 >/tmp/dump-play.log 2>&1 &
dump=$!
wait_receiver vcan0
canplayer -I $S/data/stage1.log vcan0=can0
check "canplayer replays stage1.log" $?
usleep 200000
kill $dump
wait $dump 2>/dev/null
echo "--- candump -L vcan0 (frames replayed by canplayer) ---"
cat /tmp/dump-play.log
frames_of $S/data/stage1.log >/tmp/want-play.txt
frames_of /tmp/dump-play.log >/tmp/got-play.txt
cmp -s /tmp/want-play.txt /tmp/got-play.txt
check "candump sees every frame canplayer replayed, in order" $?
grep -c '^(' /tmp/dump-play.log | sed 's/^/frames on vcan0: /'
cp /tmp/dump-send.log /tmp/dump-play.log $O/ 2>/dev/null

# --- stage 2: starfixd on vcan0 -------------------------------------------------------
if [ -x $S/stage2.sh ]; then
	. $S/stage2.sh
fi

exit $failed
