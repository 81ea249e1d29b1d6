#!/usr/bin/env bash
# Installs the system packages ballstriker needs on Debian/Ubuntu (OpenCV and
# clang for the opencv crate's bindings, tmux for the console's end-to-end
# test) and cargo-nextest (the test runner), then fetches the crates. Safe
# to run again.
set -euo pipefail
pkgs=(libopencv-dev clang libclang-dev pkg-config tmux)
missing=()
for p in "${pkgs[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  SUDO=""
  if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${missing[@]}"
fi
# The test runner (`make test`): every test in its own process.
if ! cargo nextest --version >/dev/null 2>&1; then
  cargo install --locked cargo-nextest
fi
cargo fetch --locked
