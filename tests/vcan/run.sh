#!/usr/bin/env bash
# The real SocketCAN stack, tested in a VM: a stock Debian kernel booted by qemu from a
# small initramfs (build-image.sh), with the repository and the host-built binaries shared
# over virtio-9p. Inside, vcan0 must carry what cansend and canplayer put on it (stage 1)
# and, when starfixd and starfix are built, starfixd must read the golden CAN recordings
# from vcan0 and publish the same fixes as the offline `starfix solve` (stage 2).
# See docs/vcan.md.
#
# Usage: tests/vcan/run.sh [--bzimage] [--stage1]
#   --bzimage  boot the compressed bzImage (slower) instead of the PVH vmlinux
#   --stage1   only the can-utils checks, even when starfix binaries exist
# Environment:
#   VCAN_CACHE     image cache (default tests/vcan/.cache), keyed by package versions
#   VCAN_BIN_DIR   where starfixd/starfix are (default: $CARGO_TARGET_DIR or target/,
#                  the newer of release/ and debug/)
#   VCAN_TIMEOUT   seconds the VM may run (default: 90 + 90 per stage-2 case + the waits);
#                  a VM that has not reached /init after 90 s counts as hung; one retry
#   VCAN_FIX_WAIT  seconds the guest waits for the service's last fixes (default 120)
#   VCAN_NO_INSTALL=1  never call apt-get (fail instead when something is missing)
#   VCAN_REQUIRE_STAGE2=1  fail, rather than skip stage 2, when it cannot run
# Exit: 0 all checks passed, 1 a check failed or the VM never reported.
set -euo pipefail

here=$(cd "$(dirname "$0")" && pwd)
repo=$(cd "$here/../.." && pwd)
cache=${VCAN_CACHE:-$here/.cache}
fix_wait=${VCAN_FIX_WAIT:-120}
kernel_kind=vmlinux
stage1_only=0
for a in "$@"; do
	case $a in
	--bzimage) kernel_kind=bzImage ;;
	--stage1) stage1_only=1 ;;
	-h | --help)
		sed -n '2,/^set -euo/p' "$0" | sed '$d; s/^# \{0,1\}//'
		exit 0
		;;
	*)
		echo "run.sh: unknown argument $a" >&2
		exit 1
		;;
	esac
done

t_all=$SECONDS
timings=()
lap() { timings+=("$(printf '%-48s %4d s' "$1" $((SECONDS - $2)))"); }
say() { echo "vcan: $*"; }

# --- 1. host tools ---------------------------------------------------------------------
t=$SECONDS
need=()
have_pkg() { [ "$(dpkg-query -W -f '${Status}' "$1" 2>/dev/null)" = "install ok installed" ]; }
command -v qemu-system-x86_64 >/dev/null || need+=(qemu-system-x86)
# The static busybox: the dynamic `busybox` package would need its libraries in the VM.
have_pkg busybox-static || need+=(busybox-static)
command -v candump >/dev/null || need+=(can-utils)
command -v cpio >/dev/null || need+=(cpio)
command -v depmod >/dev/null || need+=(kmod)
command -v xz >/dev/null || need+=(xz-utils)
command -v jq >/dev/null || need+=(jq) # stage 2's comparison of FIX objects
if [ ${#need[@]} -gt 0 ]; then
	if [ "${VCAN_NO_INSTALL:-0}" = 1 ] || [ "$(id -u)" != 0 ]; then
		say "missing packages: ${need[*]} (install them, or run as root)"
		exit 1
	fi
	say "installing ${need[*]}"
	export DEBIAN_FRONTEND=noninteractive
	apt-get update -q >/dev/null
	apt-get install -y -q --no-install-recommends "${need[@]}" >/dev/null
fi
# apt-get download needs package lists: a fresh container has none.
if ! apt-cache policy linux-image-amd64 2>/dev/null | grep -q 'Candidate: [0-9]'; then
	[ "$(id -u)" = 0 ] && [ "${VCAN_NO_INSTALL:-0}" != 1 ] && apt-get update -q >/dev/null
fi
lap "host packages" $t

# --- 2. kernel and initramfs (cached) ---------------------------------------------------
t=$SECONDS
mkdir -p "$cache"
# One builder at a time per cache (parallel CI jobs on one machine).
exec 9>"$cache/.lock"
flock 9
img=$("$here/build-image.sh" "$cache")
flock -u 9
lap "kernel + initramfs (cached or built)" $t

# --- 3. what the VM gets: stage (read-only) and out (writable) --------------------------
run=$(mktemp -d "$cache/run.XXXXXX")
# On exit (also when interrupted) our qemu, if it still runs, goes with the run dir.
trap '[ -s "$run/qemu.pid" ] && kill "$(cat "$run/qemu.pid")" 2>/dev/null; rm -rf "$run"' EXIT
stage=$run/stage
out=$cache/out # kept after the run for inspection
rm -rf "$out"
mkdir -p "$stage/data" "$stage/bin" "$stage/lib" "$out"
cp "$here/guest.sh" "$stage/"
cp "$here/data/stage1.log" "$stage/data/"

# Host-built binaries for stage 2: shared as they are (dynamically linked against the
# host's glibc, which is the one in the initramfs), plus any library ldd lists that the
# image does not carry.
bin_dir=${VCAN_BIN_DIR:-}
if [ -z "$bin_dir" ]; then
	tgt=${CARGO_TARGET_DIR:-$repo/target}
	# The newer of the release and debug builds (a stale one must not be tested).
	for d in "$tgt/release" "$tgt/debug"; do
		if [ -x "$d/starfixd" ] && [ -x "$d/starfix" ]; then
			if [ -z "$bin_dir" ] || [ "$d/starfixd" -nt "$bin_dir/starfixd" ]; then bin_dir=$d; fi
		fi
	done
fi
stage2=0
echo "$fix_wait" >"$stage/fix-wait"
if [ "$stage1_only" = 0 ] && [ -n "$bin_dir" ] && [ -f "$here/stage2.sh" ]; then
	stage2=1
	mkdir -p "$stage/sim" "$stage/cases"
	for b in starfixd starfix; do
		# Stripped: a debug build is ~100 MB, mostly DWARF, slow to page in over 9p under
		# emulation (strip comes with binutils, which cargo's linker needs anyway).
		strip -o "$stage/bin/$b" "$bin_dir/$b" 2>/dev/null || cp "$bin_dir/$b" "$stage/bin/"
		{ ldd "$bin_dir/$b" || true; } | awk '/=> \// { print $3 }' | while read -r lib; do
			cp -Ln "$lib" "$stage/lib/" 2>/dev/null || true
		done
	done
	t=$SECONDS
	"$here/stage2-host.sh" prepare "$repo" "$stage"
	lap "stage 2 preparation (offline solve)" $t
	if [ -s "$stage/cases.list" ]; then
		cp "$here/stage2.sh" "$stage/"
		chmod +x "$stage/stage2.sh"
		say "stage 2: starfixd and starfix from $bin_dir; cases: $(tr '\n' ' ' <"$stage/cases.list")"
	else
		stage2=0
		say "stage 2 SKIPPED: no case that \`starfix solve\` solves (golden CAN recordings in tests/replay/, scenarios in tests/vcan/scenarios/)"
		[ "${VCAN_REQUIRE_STAGE2:-0}" = 1 ] && exit 1
	fi
elif [ "$stage1_only" = 0 ]; then
	say "stage 2 SKIPPED: no starfixd/starfix built (cargo build -p starfix-daemon --bins)"
	[ "${VCAN_REQUIRE_STAGE2:-0}" = 1 ] && exit 1
fi

ncases=0
[ "$stage2" = 1 ] && ncases=$(wc -l <"$stage/cases.list")
timeout_s=${VCAN_TIMEOUT:-$((90 + ncases * (90 + fix_wait)))}
boot_s=90

# --- 4. boot ---------------------------------------------------------------------------
# KVM only where it can run a stock kernel: a writable /dev/kvm backed by the hardware
# modules. (A software KVM such as kvm_pvm exposes /dev/kvm but cannot boot this kernel.)
accel=(-accel tcg)
accel_name=tcg
if [ -w /dev/kvm ] && { [ -d /sys/module/kvm_intel ] || [ -d /sys/module/kvm_amd ]; }; then
	accel=(-accel kvm -cpu host)
	accel_name=kvm
fi

boot() { # kernel file, console log
	local share=() qemu t=0
	share+=(-fsdev "local,id=repo,path=$repo,security_model=none,readonly=on")
	share+=(-device virtio-9p-pci,fsdev=repo,mount_tag=repo)
	share+=(-fsdev "local,id=stage,path=$stage,security_model=none,readonly=on")
	share+=(-device virtio-9p-pci,fsdev=stage,mount_tag=stage)
	share+=(-fsdev "local,id=out,path=$out,security_model=none")
	share+=(-device virtio-9p-pci,fsdev=out,mount_tag=out)
	# Console bytes pass through sed (SeaBIOS's terminal escapes and CRs removed) to the
	# log and to our stdout.
	rm -f "$run/qemu.pid"
	qemu-system-x86_64 -nographic -serial stdio -monitor none -nodefaults -no-reboot \
		-pidfile "$run/qemu.pid" "${accel[@]}" -m 512 -smp 1 \
		-kernel "$1" -initrd "$img/initramfs.gz" \
		-append "console=ttyS0 panic=-1 quiet" \
		"${share[@]}" </dev/null 2>&1 |
		sed -u 's/\x1b\[[0-9;?]*[a-zA-Z]//g; s/\x1bc//g; s/\r$//' | tee "$2" &
	qemu=$!
	# Watchdog: no /init within boot_s seconds, or no verdict within timeout_s: hung.
	while kill -0 $qemu 2>/dev/null; do
		sleep 1
		t=$((t + 1))
		if { [ $t -ge $boot_s ] && ! grep -aq 'VCAN-BOOTED:' "$2"; } || [ $t -ge "$timeout_s" ]; then
			say "VM hung after $t s: killing it"
			[ -s "$run/qemu.pid" ] && kill "$(cat "$run/qemu.pid")" 2>/dev/null || true
			break
		fi
	done
	wait $qemu 2>/dev/null || true
}

result=""
for attempt in 1 2; do
	t=$SECONDS
	say "boot $attempt: $kernel_kind, $accel_name, timeout ${timeout_s} s (${boot_s} s to reach /init)"
	boot "$img/$kernel_kind" "$out/console.log"
	lap "VM boot + test (attempt $attempt, $kernel_kind, $accel_name)" $t
	result=$(grep -a '^VCAN-RESULT:' "$out/console.log" | tail -n1 || true)
	if [ -n "$result" ]; then break; fi
	say "no verdict from the VM"
	# Hung (timeout) or died without a verdict: once more, and from the bzImage if the
	# PVH entry never even reached /init.
	# (SeaBIOS leaves no newline before it: not anchored.)
	grep -aq 'VCAN-BOOTED:' "$out/console.log" || kernel_kind=bzImage
done

status=1
case $result in
"VCAN-RESULT: PASS") status=0 ;;
esac

# --- 5. stage 2, host side: the service's fixes against the offline solve ---------------
if [ "$stage2" = 1 ] && [ -n "$result" ]; then
	t=$SECONDS
	if ! "$here/stage2-host.sh" compare "$repo" "$stage" "$out"; then
		status=1
		result="$result; stage 2 comparison failed"
	fi
	lap "stage 2 comparison (host)" $t
fi

lap "total" $t_all
echo "vcan: timings"
printf '  %s\n' "${timings[@]}"
if [ "$status" = 0 ]; then say "PASS"; else say "FAIL (${result:-no verdict})"; fi
exit "$status"
