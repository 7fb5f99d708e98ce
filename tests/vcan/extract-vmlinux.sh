#!/usr/bin/env bash
# Extract the uncompressed ELF vmlinux from a bzImage: the logic of the kernel's
# scripts/extract-vmlinux, reduced to the compressors Debian uses (xz since 5.x; the
# others kept for other kernels). Finds each occurrence of the compressed payload's
# magic, decompresses from there, keeps the first result that is an ELF file.
# Usage: extract-vmlinux.sh BZIMAGE OUT
set -euo pipefail
img=$1 out=$2
tmp=$(mktemp)
trap 'rm -f "$tmp"' EXIT

is_elf() { cmp -s -n 4 "$1" <(printf '\177ELF'); }

# $1 magic (printf octal escapes), $2 a marker string not in the magic, $3 decompressor.
try() {
	local pos
	# `tr` turns each magic's first byte into a newline followed by the marker, so that
	# grep -b reports the byte offset of every candidate.
	for pos in $(tr "$1\n$2" "\n$2=" <"$img" | grep -abo "^$2"); do
		pos=${pos%%:*}
		tail -c+"$pos" "$img" | $3 >"$tmp" 2>/dev/null || true
		if is_elf "$tmp"; then
			mv "$tmp" "$out"
			return 0
		fi
	done
	return 1
}

try '\3757zXZ\000' abcde 'xz -dc' && exit 0
try '\050\265\057\375' xxx 'zstd -dc' && exit 0
try '\037\213\010' xy 'gzip -dc' && exit 0
try '\135\0\0\0' xxx 'xz -dc --format=lzma' && exit 0
echo "extract-vmlinux: no ELF payload found in $img" >&2
exit 1
