#!/bin/sh
# SPDX-License-Identifier: Apache-2.0
# The built man pages: each renders with man(1) without a groff error (line-adjustment and table
# width notes aside), fits 80 columns, names itself, carries the README section it includes (no include marker
# left), and the reference keys of joule.yaml(5) are the README's.
# usage: check_pages.sh MANDIR README
set -eu
dir=$1 readme=$2
status=0
fail() { echo "FAIL: $*"; status=1; }
for page in jouled.8 joulectl.1 joule-vdrive.1 joule-profile.1 joule.yaml.5; do
  f=$dir/$page
  [ -s "$f" ] || { fail "$page is missing"; continue; }
  text=$(MANWIDTH=100 man -l "$f" 2>/dev/null) || fail "$page: man -l failed"
  name=${page%.*}
  echo "$text" | grep -q "^NAME" || fail "$page has no NAME"
  echo "$text" | grep -q "$name - " || fail "$page does not name $name"
  grep -q "include README" "$f" && fail "$page: an include marker is left"
  # Read at 80 columns: no line wider (characters, not bytes).
  wide=$(MANWIDTH=80 man -l "$f" 2>/dev/null | /usr/bin/python3 -c 'import sys
print("\n".join(l.rstrip("\n") for l in sys.stdin if len(l.rstrip("\n")) > 80))')
  [ -z "$wide" ] || fail "$page has lines over 80 columns: $wide"
  problems=$(groff -k -man -Tutf8 -ww -z "$f" 2>&1 | grep -v "cannot adjust line\|table wider" || true)
  [ -z "$problems" ] || fail "$page: $problems"
done
grep -q "Start-up, in order" "$dir/jouled.8" || fail "jouled.8 lacks the README's jouled section"
grep -q "control.socket" "$dir/joulectl.1" || fail "joulectl.1 lacks the control socket section"
# Every key of the README's configuration table is in joule.yaml(5).
keys=$(sed -n '/^## Configuration reference/,/^## /p' "$readme" | grep -o '^| `[][a-z_./]*`' | tr -d '|` ')
[ -n "$keys" ] || fail "no keys found in the README's reference"
for k in $keys; do
  grep -qF -- "$k" "$dir/joule.yaml.5" || fail "joule.yaml.5 lacks $k"
done
[ $status -eq 0 ] && echo "man pages: $(echo "$keys" | wc -l) configuration keys, 5 pages"
exit $status
