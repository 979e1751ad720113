#!/usr/bin/env bash
# What CI must run for the protocol's model checking, mutants, adversary and
# fuzz regressions, beyond `cargo test --workspace --release` (which already
# runs tests/model.rs, tests/link_model.rs, tests/adversary.rs and the unit
# tests of `auth`).
# Stable toolchain only. Usage: protocol/check-extra.sh
set -euo pipefail
cd "$(dirname "$0")/.."

step() { printf '\n==> %s\n' "$*"; }
started=$SECONDS

# The model check itself (tests/model.rs, every configuration) runs in
# `cargo test --workspace --release`; here only its mutants, which need a
# build of the protocol with a feature each.
# Each deliberately broken variant must be caught: the test fails unless
# the checker finds a counterexample to an always-property.
for mutant in mutant-no-persist-prepared mutant-volatile-seq mutant-decision-ignores-txn; do
    step "mutant $mutant must be caught"
    cargo test -p protocol --release --features "$mutant" --test model -- --nocapture
done

# The link model (tests/link_model.rs) likewise runs in `cargo test
# --workspace --release`; its planted bug must be caught the same way.
for mutant in mutant-evict-floor; do
    step "mutant $mutant must be caught by the link model"
    cargo test -p protocol --release --features "$mutant" --test link_model -- --nocapture
done

step "fuzz corpus and crash regressions, replayed on stable"
CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$PWD/target}/fuzz-harness" \
    cargo test --release --manifest-path fuzz/Cargo.toml -p fuzz-harness

step "protocol/check-extra.sh passed in $((SECONDS - started)) s"
