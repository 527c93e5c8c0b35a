#!/usr/bin/env bash
# Installs what a fresh machine lacks to build highs-sys: cmake and libclang (bindgen),
# and ccache to make HiGHS rebuilds cheap; and for scripts/reliability.sh, curl and
# Python's venv (its tools come from PyPI); and for the browser tests of the pages
# (tests/ui_browser.rs), Debian's Chromium and its chromedriver. Does nothing when they
# are present.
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
if [ ${#need[@]} -gt 0 ]; then
  echo "installing: ${need[*]}"
  SUDO=""
  [ "$(id -u)" -eq 0 ] || SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${need[@]}" >/dev/null
fi
