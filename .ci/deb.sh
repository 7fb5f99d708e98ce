#!/usr/bin/env bash
# The Debian package against docs/interface.md ("cargo deb -p starfix-daemon"): its contents and
# control data, lintian, and (with --install, on a disposable machine as root: CI) a real
# dpkg -i / dpkg -P that must create the user and the directories, copy the IERS files, and
# neither enable nor start the service.
set -euo pipefail
deb=${1:?usage: .ci/deb.sh PACKAGE.deb [--install]}
install=${2:-}
fail() { echo "deb: $*" >&2; exit 1; }

contents=$(dpkg-deb -c "$deb")
for p in ./usr/bin/starfixd ./usr/bin/starfix \
    ./usr/lib/systemd/system/starfixd.service \
    ./usr/lib/sysusers.d/starfix.conf ./usr/lib/tmpfiles.d/starfix.conf \
    ./etc/starfix/rig.toml \
    ./usr/share/starfix/finals2000A.all ./usr/share/starfix/Leap_Second.dat \
    ./usr/share/starfix/gravity/egm96.egm ./usr/share/starfix/gravity/egm96.egm.cof \
    ./usr/share/doc/starfix/copyright; do
    grep -q " $p\$" <<<"$contents" || fail "missing $p"
done
grep -q '^-rwxr-xr-x .* ./usr/bin/starfixd$' <<<"$contents" || fail "starfixd not 0755"
info=$(dpkg-deb -I "$deb")
grep -q '^ Package: starfix$' <<<"$info" || fail "package name is not starfix"
for s in postinst prerm postrm conffiles; do
    grep -q " $s\$" <<<"$info" || grep -qw "$s" <<<"$info" || fail "no $s"
done
dpkg-deb -f "$deb" Package Version Architecture
[ "$(dpkg-deb --ctrl-tarfile "$deb" | tar -xO ./conffiles)" = /etc/starfix/rig.toml ] ||
    fail "conffiles is not exactly /etc/starfix/rig.toml"
case "$(basename "$deb")" in
starfix_*_"$(dpkg-deb -f "$deb" Architecture)".deb) ;;
*) fail "file name $(basename "$deb") is not starfix_<version>_<arch>.deb" ;;
esac
echo "deb: contents and control as docs/interface.md lists"

# lintian: errors fail; warnings are shown. Suppressed, with the reason:
#   no-manual-page: the binaries document themselves with --help (docs/interface.md), no man pages yet;
#   initial-upload-closes-no-bugs / debian-changelog-file-missing: built from a cargo
#     workspace, not a Debian source package with a changelog;
#   bogus-mail-host: the project has no maintainer address yet (daemon/Cargo.toml
#     [package.metadata.deb] maintainer); set one and drop this.
lintian --fail-on error --suppress-tags \
    no-manual-page,debian-changelog-file-missing,initial-upload-closes-no-bugs,bogus-mail-host \
    "$deb" || fail "lintian reported errors"
echo "deb: lintian passed (no errors)"

[ "$install" = --install ] || exit 0
[ "$(id -u)" = 0 ] || fail "--install needs root"
dpkg -i "$deb"
getent passwd starfix >/dev/null || fail "no user starfix"
id -nG starfix | grep -qw dialout || fail "starfix not in dialout"
for d in /etc/starfix /var/log/starfix /var/lib/starfix; do
    [ -d "$d" ] || fail "no $d"
done
[ "$(stat -c %U:%G:%a /var/lib/starfix)" = starfix:starfix:750 ] || fail "/var/lib/starfix: $(stat -c %U:%G:%a /var/lib/starfix)"
[ "$(stat -c %U:%G:%a /var/log/starfix)" = starfix:starfix:750 ] || fail "/var/log/starfix: $(stat -c %U:%G:%a /var/log/starfix)"
cmp /usr/share/starfix/finals2000A.all /var/lib/starfix/finals2000A.all || fail "IERS file not copied"
cmp /usr/share/starfix/Leap_Second.dat /var/lib/starfix/Leap_Second.dat || fail "leap file not copied"
if command -v systemctl >/dev/null && [ -d /run/systemd/system ]; then
    ! systemctl is-enabled --quiet starfixd || fail "starfixd was enabled"
    ! systemctl is-active --quiet starfixd || fail "starfixd was started"
fi
starfixd --check-config --config /etc/starfix/rig.toml || fail "the shipped example fails --check-config"
# Upgrade in place (the same version again): the operator's IERS file is not overwritten.
echo "operator's file" >/var/lib/starfix/finals2000A.all
dpkg -i "$deb"
grep -q "operator's file" /var/lib/starfix/finals2000A.all || fail "reinstall overwrote the IERS file"
dpkg -P starfix
[ ! -e /usr/bin/starfixd ] || fail "starfixd left after purge"
[ -d /var/lib/starfix ] || fail "purge removed /var/lib/starfix (the operator's data)"
rm -rf /var/lib/starfix /var/log/starfix /etc/starfix
userdel starfix 2>/dev/null || true
getent group starfix >/dev/null && groupdel starfix 2>/dev/null || true
echo "deb: installed, checked and purged"
