#!/usr/bin/env bash
# Debian packages graspgmm needs: Ipopt (for cyipopt, the iCub generator) and what builds it;
# chromium and its chromedriver for the viewer's browser test (tests/test_view_browser.py).
# Installs only what is missing, so re-running is cheap. Needs root (CI and these machines are).
set -euo pipefail
packages=(coinor-libipopt-dev liblapack-dev libblas-dev pkg-config build-essential chromium chromium-driver)
missing=()
for p in "${packages[@]}"; do
  dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "installing system packages: ${missing[*]}"
  SUDO=""
  [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get update -q
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -q --no-install-recommends "${missing[@]}"
fi
