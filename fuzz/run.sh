#!/usr/bin/env bash
# Runs every fuzz target for SECONDS each (libFuzzer, nightly) and prints the
# executions per target. Usage: fuzz/run.sh SECONDS [TARGET...] (every target
# when none is named; two calls with different targets may run side by side,
# one a core).
#
# Each target starts from its committed seed corpus (fuzz/corpus/<target>/)
# and grows a scratch copy under fuzz/target/corpus/, so the committed corpus
# stays small. A crash input lands in fuzz/artifacts/<target>/; the script
# carries on with the other targets and exits non-zero at the end. To keep a
# crash as a regression, copy it to fuzz/regressions/<target>/ (replayed on
# stable by fuzz/harness/tests/corpus.rs).
set -euo pipefail
seconds="${1:?usage: fuzz/run.sh SECONDS [TARGET...]}"
shift
cd "$(dirname "$0")"

if ! rustup toolchain list | grep -q '^nightly'; then
    echo "fuzz/run.sh needs the nightly toolchain (rustup toolchain install nightly)" >&2
    exit 2
fi
if ! command -v cargo-fuzz >/dev/null; then
    cargo install cargo-fuzz --locked
fi
export CARGO_TARGET_DIR="$PWD/target"

failed=()
known=$(cargo +nightly fuzz list)
targets=("$@")
if [ "${#targets[@]}" -eq 0 ]; then
    read -r -a targets <<<"$(echo $known)"
fi
for target in "${targets[@]}"; do
    if ! grep -qx "$target" <<<"$known"; then
        echo "fuzz/run.sh: no fuzz target named '$target' (the targets: $(echo $known))" >&2
        exit 2
    fi
done
for target in "${targets[@]}"; do
    work="target/corpus/$target"
    mkdir -p "$work" "corpus/$target"
    cp -n corpus/"$target"/* "$work"/ 2>/dev/null || true
    log="target/fuzz-$target.log"
    if cargo +nightly fuzz run "$target" "$work" -- \
        -max_total_time="$seconds" -print_final_stats=1 -max_len=512 >"$log" 2>&1; then
        status=ok
    else
        status=CRASH
        failed+=("$target")
    fi
    execs=$(grep -m1 'stat::number_of_executed_units' "$log" | awk '{print $2}')
    echo "$target: ${execs:-?} executions in ${seconds} s ($status; log: fuzz/$log)"
done

if [ "${#failed[@]}" -gt 0 ]; then
    echo "crashed: ${failed[*]} (inputs in fuzz/artifacts/)" >&2
    exit 1
fi
