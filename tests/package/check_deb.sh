#!/bin/sh
# SPDX-License-Identifier: Apache-2.0
# The Debian package in a throw-away root (dpkg --root, maintainer scripts run chrootless with
# DPKG_ROOT): lintian finds no error; it installs; its postinst creates the joule user in that root;
# the /etc/joule files are conffiles; the installed jouled checks the installed configuration;
# the man pages open; a purge leaves nothing behind.
# usage: check_deb.sh joule_VERSION_ARCH.deb, or check_deb.sh --build SOURCE_DIR (scripts/package first)
set -eu
if [ "$1" = --build ]; then
  deb=$("$2/scripts/package" | tail -n 1)
else
  deb=$(realpath "$1")
fi
root=$(mktemp -d /tmp/joule-deb-root.XXXXXX)
trap 'rm -rf "$root"' EXIT
fail() { echo "FAIL: $*"; exit 1; }

echo "== lintian"
lintian --fail-on error "$deb" 2>/dev/null || fail "lintian reports errors: $(lintian "$deb" 2>/dev/null)"

echo "== dpkg --root $root -i"
mkdir -p "$root/var/lib/dpkg/info" "$root/var/lib/dpkg/updates" "$root/etc"
: >"$root/var/lib/dpkg/status"
# The root has no libc of its own: the binaries run with the host's, so dependencies are forced.
dpkg --root="$root" --log=/dev/null --force-script-chrootless --force-depends -i "$deb" >"$root/dpkg.out" 2>&1 ||
  fail "dpkg could not install $deb: $(cat "$root/dpkg.out")"
grep -i "warning\|error" "$root/dpkg.out" | grep -v "dependency problems\|depends on" || true
grep -q '^joule:' "$root/etc/passwd" || fail "postinst did not create the joule user in the root"
grep -q '^joule:' "$root/etc/group" || fail "postinst did not create the joule group in the root"
status=$(dpkg --root="$root" -s joule)
echo "$status" | grep -q '^Status: install ok installed' || fail "not installed: $status"
echo "$status" | grep -q '/etc/joule/joule.yaml [0-9a-f]' || fail "/etc/joule/joule.yaml is not a conffile"
for f in usr/sbin/jouled usr/bin/joulectl usr/bin/joule-profile usr/bin/joule-vdrive lib/systemd/system/jouled.service \
  usr/lib/sysusers.d/joule.conf usr/lib/sysctl.d/60-joule.conf usr/share/bash-completion/completions/joulectl \
  usr/share/man/man5/joule.yaml.5.gz usr/lib/python3/dist-packages/joule/__init__.py; do
  [ -e "$root/$f" ] || fail "$f is not in the package"
done
# No path of the tree it was built in: the simulation module is looked for where it is installed.
if grep -aq "build-package" "$root/usr/sbin/jouled"; then fail "jouled carries a build-tree path"; fi
[ -e "$root/usr/lib/$(dpkg-architecture -qDEB_HOST_MULTIARCH 2>/dev/null || echo x86_64-linux-gnu)/joule/joule-sim.so" ] ||
  fail "joule-sim.so is not in libdir/joule"
copyright=$root/usr/share/doc/joule/copyright
grep -q '^Format: https://www.debian.org/doc/packaging-manuals/copyright-format/1.0/' "$copyright" &&
  grep -q '^License: Apache-2.0' "$copyright" || fail "the copyright file is not DEP-5 with License: Apache-2.0"

echo "== the installed jouled checks the installed configuration"
# It also checks what start-up needs: the group joule, which postinst made in the root's /etc/group.
unshare -m --propagation private sh -c 'mount --bind "$1/etc/group" /etc/group &&
  exec "$1/usr/sbin/jouled" --check --config "$1/etc/joule/joule.yaml"' _ "$root" ||
  fail "jouled --check refused the shipped joule.yaml"
printf 'axes: [{name: a, node: 2, motor: {torque_constant: 0.1}}]\ncontrol: {group: no-such-group}\n' >"$root/nogroup.yaml"
why=$("$root/usr/sbin/jouled" --check --config "$root/nogroup.yaml" 2>&1) && fail "a missing control.group passed --check"
echo "$why" | grep -q "control.group 'no-such-group' does not exist" || fail "--check did not name the missing group: $why"
# demo.yaml names the installed EDS by its absolute path: checked where /usr/share is the root's.
unshare -m --propagation private sh -c 'mount -t tmpfs tmpfs /usr/share && mkdir /usr/share/joule &&
  mount --bind "$1/usr/share/joule" /usr/share/joule && exec "$1/usr/sbin/jouled" --check --config "$1/etc/joule/demo.yaml"' \
  _ "$root" || fail "jouled --check refused the shipped demo.yaml with the shipped EDS"
printf 'axes: [{name: a, node: 2, motor: {torque_constant: 0.1}, typo: 1}]\n' >"$root/bad.yaml"
if "$root/usr/sbin/jouled" --check --config "$root/bad.yaml" 2>/dev/null; then fail "a typo passed --check"; fi
man -l "$root/usr/share/man/man8/jouled.8.gz" >/dev/null 2>&1 || fail "jouled(8) does not open"

echo "== the installed Python client moves an axis of the installed jouled on the simulated bus"
multiarch=$(dpkg-architecture -qDEB_HOST_MULTIARCH 2>/dev/null || echo x86_64-linux-gnu)
sim=$root/sim
mkdir -p "$sim"
sed "s|/tmp/joule-sim|$sim|" "$root/etc/joule/sim.yaml" >"$sim/sim.yaml"
JOULE_SIM_MODULE=$root/usr/lib/$multiarch/joule/joule-sim.so "$root/usr/sbin/jouled" --config "$sim/sim.yaml" \
  >"$sim/jouled.out" 2>&1 &
jouled=$!
PYTHONPATH=$root/usr/lib/python3/dist-packages /usr/bin/python3 - "$root" "$sim/jouled.sock" <<'EOF' ||
import sys, time
import joule
root, sock = sys.argv[1], sys.argv[2]
assert joule.__file__.startswith(root), f"joule imported from {joule.__file__}, not from the package"
end = time.monotonic() + 30
while True:
    try:
        with joule.Client(sock, timeout=2) as j:
            if all(a["enable"] == "enabled" for a in j.status()["axes"]):
                break
    except joule.JouleError:
        pass
    assert time.monotonic() < end, "jouled did not enable its axes in 30 s"
    time.sleep(0.2)
with joule.Client(sock) as j:
    (r,) = j.move({"lift": 0.5}, duration=3)
    assert r["result"] == "completed", r
    print(f"moved lift 0.5 rad: predicted {r['predicted_copper_j']:.4g} J, measured {r['measured_copper_j']:.4g} J")
EOF
  { kill "$jouled" 2>/dev/null; fail "the installed Python client could not move an axis: $(cat "$sim/jouled.out")"; }
kill -TERM "$jouled"
wait "$jouled" || fail "the installed jouled did not end cleanly on SIGTERM: $(cat "$sim/jouled.out")"
grep -q '^/etc/joule/sim.yaml$' "$root/var/lib/dpkg/info/joule.conffiles" || fail "/etc/joule/sim.yaml is not a conffile"

echo "== dpkg --purge"
dpkg --root="$root" --log=/dev/null --force-script-chrootless --purge joule >"$root/dpkg.out" 2>&1 ||
  fail "purge failed: $(cat "$root/dpkg.out")"
[ ! -e "$root/usr/sbin/jouled" ] || fail "jouled is still there after the purge"
[ ! -e "$root/etc/joule/joule.yaml" ] || fail "the conffile is still there after the purge"
echo "package: $(basename "$deb") installs, checks its configuration and purges cleanly"
