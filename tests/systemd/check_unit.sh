#!/bin/bash
# SPDX-License-Identifier: Apache-2.0
# jouled.service against systemd itself: `systemd-analyze verify` prints nothing, and the
# offline security analysis keeps the exposure at or below $2 (systemd's scale: 0 best, 10 worst).
set -u
unit_src=$1 jouled=$2 max_exposure=$3
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
# The unit names the installed path; verify checks that ExecStart exists, so use the built one.
sed "s|/usr/sbin/jouled|$jouled|" "$unit_src" > "$dir/jouled.service"
out=$(systemd-analyze verify "$dir/jouled.service" 2>&1)
status=$?
if [ $status -ne 0 ] || [ -n "$out" ]; then
  echo "systemd-analyze verify (status $status):"
  echo "$out"
  exit 1
fi
echo "systemd-analyze verify: clean"
sec=$(systemd-analyze security --offline=true "$dir/jouled.service" 2>&1)
exposure=$(echo "$sec" | sed -n 's/.*Overall exposure level for jouled.service: \([0-9.]*\).*/\1/p')
if [ -z "$exposure" ]; then
  echo "no exposure level in:"
  echo "$sec"
  exit 1
fi
echo "systemd-analyze security --offline=true: exposure $exposure (at most $max_exposure)"
awk -v e="$exposure" -v m="$max_exposure" 'BEGIN { exit !(e <= m) }'
