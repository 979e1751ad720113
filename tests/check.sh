#!/usr/bin/env bash
# Every test and check of the project. Installs what a fresh machine lacks.
# Usage: ./tests/check.sh
set -euo pipefail
cd "$(dirname "$0")/.."

step() { printf '\n==> [%d s] %s\n' "$SECONDS" "$*"; }

step "toolchain: thumbv7em-none-eabihf target, rustfmt, clippy"
rustup target add thumbv7em-none-eabihf
rustup component add rustfmt clippy

step "format"
cargo fmt --all -- --check

step "lints (warnings are errors)"
cargo clippy --workspace --all-targets -- -D warnings

step "firmware and protocol cross-compile for the Cortex-M4F"
cargo build -p firmware -p protocol --target thumbv7em-none-eabihf --release

step "the engine depends on no plotting or CLI crate"
if cargo tree -p swarm-sim -e normal --prefix none | grep -E '^(plotters|mcap|clap|indicatif) '; then
  echo "swarm-sim must not depend on the crates above" >&2
  exit 1
fi

step "firmware and protocol unit tests in debug (integer overflow checks on; dependencies unoptimised, which halves this step's build)"
cargo test -p firmware -p protocol --lib --config 'profile.dev.package."*".opt-level=0'

step "tests (release: the 48-robot scenarios run in them)"
cargo test --workspace --release

# The steps below use the binaries that build made (target/release/host-sim,
# target/release/mcu): `cargo run -p host-sim` alone resolves features
# differently from the workspace and would build them again (about 70 s each).
bin="${CARGO_TARGET_DIR:-$PWD/target}/release"

step "the firmware on its MCU: Cortex-M4F image under QEMU, host/target agreement, budgets"
MCU_HOST_TOOL="$bin/mcu" ./firmware/mcu/check.sh

step "protocol: model checking, the four mutants, fuzz corpus replay"
./protocol/check-extra.sh

step "deterministic fault simulation: 6 seeds x 120 s x 48 robots for each law, eq. (16) and VFO (release; the 40- and 200-seed sweeps are commands of their own, docs/verification.md; 6 keeps CI within 25 minutes)"
"$bin/host-sim" dst --seeds 6 --duration-s 120 --scenario scenarios/paper-sim3.toml
"$bin/host-sim" dst --seeds 6 --duration-s 120 --scenario scenarios/fast-sim3.toml

step "viewer in headless Chromium (installs chromium if missing)"
HOST_SIM="$bin/host-sim" ./host-sim/tests/viewer-chromium.sh
printf '\n==> all checks passed in %d s\n' "$SECONDS"
