#!/usr/bin/env bash
# Installs what a fresh machine lacks to build highs-sys: cmake and libclang (bindgen),
# and ccache to make HiGHS rebuilds cheap; for scripts/reliability.sh, curl and
# Python's venv (its tools come from PyPI); for the browser tests of the pages
# (tests/ui/browser.rs), Debian's Chromium and its chromedriver; and Debian's PostgreSQL
# server, which the tests start throwaway instances of (scripts/pg-throwaway.sh; no
# system cluster is created or started); and Debian's mosquitto, the MQTT broker the VDA 5050
# tests start on a free loopback port with their own config (never as a system service:
# its service is kept from starting on install). Does nothing when they are present.
set -euo pipefail
need=()
command -v cmake >/dev/null 2>&1 || need+=(cmake)
if ! ls /usr/lib/x86_64-linux-gnu/libclang-[0-9]*.so* /usr/lib/llvm-*/lib/libclang.so* >/dev/null 2>&1; then
  need+=(libclang1-14)
fi
command -v ccache >/dev/null 2>&1 || need+=(ccache)
command -v curl >/dev/null 2>&1 || need+=(curl)
python3 -c 'import ensurepip, venv' >/dev/null 2>&1 || need+=(python3-venv)
[ -x /usr/bin/chromium ] || need+=(chromium)
[ -x /usr/bin/chromedriver ] || need+=(chromium-driver)
mosquitto_missing=0
command -v mosquitto >/dev/null 2>&1 || [ -x /usr/sbin/mosquitto ] || { need+=(mosquitto); mosquitto_missing=1; }
pg_missing=0
ls /usr/lib/postgresql/*/bin/initdb >/dev/null 2>&1 || { need+=(postgresql); pg_missing=1; }
if [ ${#need[@]} -gt 0 ]; then
  echo "installing: ${need[*]}"
  SUDO=""
  [ "$(id -u)" -eq 0 ] || SUDO="sudo"
  if [ "$pg_missing" -eq 1 ] && [ ! -e /etc/postgresql-common/createcluster.conf ]; then
    # The tests run their own servers: no "main" cluster listening on 5432.
    $SUDO mkdir -p /etc/postgresql-common
    echo "create_main_cluster = false" | $SUDO tee /etc/postgresql-common/createcluster.conf >/dev/null
  fi
  # No package's service is started by the install (mosquitto's would listen on 1883): a
  # policy-rc.d that refuses every start, removed afterwards unless it was there before.
  policy=/usr/sbin/policy-rc.d
  own_policy=0
  if [ "$mosquitto_missing" -eq 1 ] && [ ! -e "$policy" ]; then
    printf '#!/bin/sh\nexit 101\n' | $SUDO tee "$policy" >/dev/null
    $SUDO chmod +x "$policy"
    own_policy=1
  fi
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq \
    -o Dpkg::Options::=--force-confdef -o Dpkg::Options::=--force-confold "${need[@]}" >/dev/null
  [ "$own_policy" -eq 0 ] || $SUDO rm -f "$policy"
fi
