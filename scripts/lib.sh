# SPDX-License-Identifier: Apache-2.0
# Shared by scripts/demo and scripts/test: install what is missing, then configure and build.
# shellcheck shell=bash
set -euo pipefail

JOULE_ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
JOULE_BUILD=${JOULE_BUILD:-$JOULE_ROOT/build}

joule_log() { printf '\033[1m==> %s\033[0m\n' "$*" >&2; }

joule_install_packages() {
  local wanted=() missing=() pkg
  mapfile -t wanted < <(sed -e 's/#.*//' -e '/^[[:space:]]*$/d' "$JOULE_ROOT/scripts/packages.txt")
  for pkg in "${wanted[@]}"; do
    dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q 'install ok installed' || missing+=("$pkg")
  done
  [ ${#missing[@]} -eq 0 ] && return 0
  joule_log "installing Debian packages: ${missing[*]}"
  local sudo=()
  [ "$(id -u)" -eq 0 ] || sudo=(sudo)
  "${sudo[@]}" apt-get update -qq
  DEBIAN_FRONTEND=noninteractive "${sudo[@]}" apt-get install -y -qq --no-install-recommends "${missing[@]}"
}

joule_build() {
  joule_log "configuring and building in $JOULE_BUILD"
  local generator=()
  [ -f "$JOULE_BUILD/CMakeCache.txt" ] || generator=(-G Ninja)
  cmake -S "$JOULE_ROOT" -B "$JOULE_BUILD" "${generator[@]}" -DCMAKE_BUILD_TYPE="${JOULE_BUILD_TYPE:-RelWithDebInfo}" >/dev/null
  cmake --build "$JOULE_BUILD" --parallel "$(nproc)"
}

# The daemon's tests under ThreadSanitizer, in their own build tree: the CANopen layer, the
# daemon (cycle, queues, steering, logs) and jouled end to end on the simulated bus, whose
# real-time thread, worker, reconfiguration threads and simulated drives all run at once.
joule_tsan_tests() {
  local dir=${JOULE_TSAN_BUILD:-$JOULE_ROOT/build-tsan} flags=-fsanitize=thread t
  joule_log "ThreadSanitizer build in $dir"
  local generator=()
  [ -f "$dir/CMakeCache.txt" ] || generator=(-G Ninja)
  cmake -S "$JOULE_ROOT" -B "$dir" "${generator[@]}" -DCMAKE_BUILD_TYPE=RelWithDebInfo -DJOULE_BUILD_BENCHMARKS=OFF \
    -DCMAKE_CXX_FLAGS="$flags" -DCMAKE_EXE_LINKER_FLAGS="$flags" -DCMAKE_MODULE_LINKER_FLAGS="$flags" >/dev/null
  cmake --build "$dir" --parallel "$(nproc)" --target canopen_unit_tests daemon_unit_tests jouled_sim_tests jouled joulectl joule-sim
  for t in canopen_unit_tests daemon_unit_tests jouled_sim_tests; do
    joule_log "ThreadSanitizer: $t"
    TSAN_OPTIONS="halt_on_error=1 second_deadlock_stack=1" "$dir/tests/$t" --gtest_brief=1 || return 1
  done
}
