#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# Production binaries carry no emulator code: no symbol of joule::vdrive or joule::canopen::slave
# is defined in them. Each binary must define some joule symbol (so the check cannot pass on an
# empty or stripped file).
#   no_emulator_symbols.sh BINARY...
set -euo pipefail
status=0
for binary in "$@"; do
  symbols=$(nm -C --defined-only "$binary")
  if ! grep -q "joule::" <<<"$symbols"; then
    echo "FAIL: $binary defines no joule symbol; cannot check it" >&2; status=1; continue
  fi
  found=$(grep -m5 -E "joule::(vdrive|canopen::slave)::" <<<"$symbols" || true)
  if [ -n "$found" ]; then
    echo "FAIL: $binary holds emulator code:" >&2; echo "$found" >&2; status=1
  else
    echo "ok: $binary ($(grep -c "joule::" <<<"$symbols") joule symbols, none from the emulator)"
  fi
done
exit $status
