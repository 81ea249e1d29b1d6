#!/usr/bin/env bash
# Proves rigproto (the codec), rigloop (the servo loop and its safety
# layer) and rigboard (the board's duties around the loop) build without
# std: each crate alone with no default features, then a no_std static
# library that links all three with its own panic handler (which fails to
# build if anything pulled std in).
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$here/../../target}"
cargo build --locked -p rigproto --no-default-features --manifest-path "$here/../../Cargo.toml"
cargo build --locked -p rigloop --no-default-features --manifest-path "$here/../../Cargo.toml"
cargo build --locked -p rigboard --no-default-features --manifest-path "$here/../../Cargo.toml"
cargo build --manifest-path "$here/nostd-probe/Cargo.toml"
echo "rigproto + rigloop + rigboard: no_std build OK"
