#!/usr/bin/env bash
# CI step: the SocketCAN test in a VM (tests/vcan/run.sh, see docs/vcan.md). Builds the
# binaries stage 2 runs (debug: the fastest to build), then runs the VM test, which installs
# qemu-system-x86, busybox-static, can-utils, cpio, kmod and xz-utils when missing and
# downloads the Debian kernel package. Needs root (apt-get) on a fresh machine.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build -p starfix-daemon --bins
exec tests/vcan/run.sh
