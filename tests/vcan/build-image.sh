#!/usr/bin/env bash
# Build (or find in the cache) the vcan test VM: a stock Debian kernel and a small
# initramfs with busybox, the CAN / vcan / virtio-9p modules and can-utils.
#
# Usage: build-image.sh CACHE_DIR
# Prints the directory holding `vmlinux` (PVH-bootable ELF), `bzImage` and
# `initramfs.gz` on stdout; progress goes to stderr.
#
# The image is keyed by the kernel package and version, the busybox, can-utils and libc
# package versions, and a hash of this script and the VM's init: any change to them
# builds a new image, an unchanged machine reuses the cached one.
set -euo pipefail

here=$(cd "$(dirname "$0")" && pwd)
cache=${1:?usage: build-image.sh CACHE_DIR}
mkdir -p "$cache/debs"
cache=$(cd "$cache" && pwd)

log() { echo "build-image: $*" >&2; }

# The flavour that matters: `linux-image-amd64` (the -cloud flavour has neither CAN nor
# 9p). It is a metapackage; the image is the package it depends on.
meta=linux-image-amd64
kpkg=$(apt-cache depends "$meta" 2>/dev/null | awk '/Depends: linux-image-[0-9]/ { print $2; exit }')
[ -n "$kpkg" ] || {
	log "cannot resolve $meta (apt-get update?)"
	exit 1
}
kver=$(apt-cache policy "$kpkg" | awk '/Candidate:/ { print $2; exit }')
pkgver() { dpkg-query -W -f '${Version}' "$1" 2>/dev/null || echo none; }
stamp="$kpkg=$kver busybox-static=$(pkgver busybox-static) can-utils=$(pkgver can-utils) libc6=$(pkgver libc6)"
hash=$(cat "$0" "$here/init" "$here/extract-vmlinux.sh" | sha256sum | cut -c1-12)
key="${kpkg}_${kver}_${hash}"
out="$cache/$key"

if [ -s "$out/vmlinux" ] && [ -s "$out/initramfs.gz" ] && [ -s "$out/bzImage" ]; then
	log "cached: $out ($stamp)"
	echo "$out"
	exit 0
fi
log "building $out ($stamp)"

deb=$(ls "$cache"/debs/"${kpkg}"_*.deb 2>/dev/null | grep -F "_$(echo "$kver" | sed 's/^[0-9]*://')_" | head -n1 || true)
if [ -z "$deb" ]; then
	t0=$SECONDS
	# apt-get download only fetches the .deb: nothing is installed on the host.
	(cd "$cache/debs" && apt-get download -q "$kpkg=$kver" >&2)
	deb=$(ls "$cache"/debs/"${kpkg}"_*.deb | head -n1)
	log "downloaded $(basename "$deb") in $((SECONDS - t0)) s"
fi

work=$(mktemp -d "$cache/work.XXXXXX")
trap 'rm -rf "$work"' EXIT
tree=$work/tree
root=$work/root
mkdir -p "$tree" "$root"

# Partial unpack: the kernel image, its config and the modules; not the docs or the
# bug-reporting scripts, and nothing runs (no maintainer scripts, no initramfs-tools).
dpkg-deb --fsys-tarfile "$deb" |
	tar -x -C "$tree" --wildcards './boot/vmlinuz-*' './boot/config-*' './lib/modules/*'
uname_r=$(ls "$tree/lib/modules")
bzimage=$tree/boot/vmlinuz-$uname_r
for opt in CONFIG_PVH CONFIG_CAN CONFIG_CAN_RAW CONFIG_CAN_VCAN CONFIG_NET_9P_VIRTIO CONFIG_9P_FS; do
	grep -qE "^$opt=[ym]" "$tree/boot/config-$uname_r" || {
		log "kernel $uname_r lacks $opt"
		exit 1
	}
done

# The package ships no modules.dep: generate it, then let modprobe resolve what each
# wanted module needs (in load order).
depmod -b "$tree" "$uname_r"
mods="virtio_pci 9pnet_virtio 9p can can_raw vcan"
mkdir -p "$root/lib/modules/$uname_r"
for m in $mods; do
	modprobe -d "$tree" -S "$uname_r" --show-depends "$m"
done | awk '$1 == "insmod" { print $2 }' | sort -u | while read -r ko; do
	rel=${ko#"$tree"/}
	mkdir -p "$root/$(dirname "$rel")"
	cp "$ko" "$root/$rel"
done
cp "$tree/lib/modules/$uname_r"/modules.{builtin,builtin.modinfo,order} "$root/lib/modules/$uname_r/"
depmod -b "$root" "$uname_r"
log "modules: $(find "$root/lib/modules" -name '*.ko' | wc -l) ($mods and their dependencies)"

# busybox-static: one binary, a symlink per applet (not for `busybox` itself, which
# --list-full may name and which would overwrite the binary with a link to itself).
mkdir -p "$root"/{bin,sbin,usr/bin,usr/sbin,lib64,etc,proc,sys,dev,tmp,run}
cp "$(command -v busybox)" "$root/bin/busybox"
"$root/bin/busybox" --list-full | while read -r applet; do
	[ "$(basename "$applet")" = busybox ] && continue
	[ -e "$root/$applet" ] || ln -s /bin/busybox "$root/$applet"
done

# Copies a dynamically linked program's libraries (as ldd lists them, interpreter
# included) to the same paths under $root.
copy_libs() {
	ldd "$1" | awk '/=> \// { print $3 } /^[ \t]*\/[^ ]+ \(0x/ { print $1 }' | while read -r lib; do
		mkdir -p "$root/$(dirname "$lib")"
		[ -e "$root/$lib" ] || cp -L "$lib" "$root/$lib"
	done
}
for tool in candump cansend canplayer cangen; do
	src=$(command -v "$tool")
	rm -f "$root/usr/bin/$tool"
	cp "$src" "$root/usr/bin/$tool"
	copy_libs "$src"
done
# What a host-built Rust binary links besides libc: run.sh stages any others beside the
# binaries, but these are almost always needed.
for lib in /lib/x86_64-linux-gnu/libgcc_s.so.1 /lib/x86_64-linux-gnu/libm.so.6; do
	[ -e "$lib" ] && mkdir -p "$root/$(dirname "$lib")" && cp -L "$lib" "$root/$lib"
done

install -m 0755 "$here/init" "$root/init"
echo "$stamp" >"$root/etc/vcan-image"

mkdir -p "$out.tmp"
(cd "$root" && find . -print0 | cpio --null -o -H newc --quiet) | gzip -1 >"$out.tmp/initramfs.gz"
cp "$bzimage" "$out.tmp/bzImage"
"$here/extract-vmlinux.sh" "$bzimage" "$out.tmp/vmlinux"
echo "$stamp" >"$out.tmp/stamp"
rm -rf "$out"
mv "$out.tmp" "$out"
# Older images and kernel packages are dead weight once a new one is built.
for old in "$cache"/linux-image-*; do
	[ "$old" = "$out" ] || rm -rf "$old"
done
for old in "$cache"/debs/*.deb; do
	[ "$old" = "$deb" ] || rm -f "$old"
done
log "built: initramfs $(du -k "$out/initramfs.gz" | cut -f1) KiB, vmlinux $(du -k "$out/vmlinux" | cut -f1) KiB"
echo "$out"
