#!/usr/bin/env bash
# The firmware on its MCU (issue 5): builds the Cortex-M4F image, runs it under
# QEMU, compares its outputs with the host's, and measures and enforces the
# flash, RAM, stack, instruction and panic budgets. Installs what a fresh
# machine lacks. Fails (non-zero) on any failure; it never skips.
# Usage: firmware/mcu/check.sh        (see firmware/mcu/README.md)
set -euo pipefail
cd "$(dirname "$0")/../.."
started_s=$(date +%s)

TARGET=thumbv7em-none-eabihf
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$PWD/target}"
OUT="$CARGO_TARGET_DIR/mcu"
ELF="$CARGO_TARGET_DIR/$TARGET/mcu/firmware-mcu"
mkdir -p "$OUT"

step() { printf '\n==> mcu: %s\n' "$*"; }
fail() { printf 'mcu: FAILED: %s\n' "$*" >&2; exit 1; }

step "tools: $TARGET target, llvm-tools, qemu-system-arm, a C compiler"
rustup target add "$TARGET"
rustup component add llvm-tools
if ! command -v qemu-system-arm >/dev/null 2>&1; then
    apt-get update && apt-get install -y qemu-system-arm
fi
if ! command -v cc >/dev/null 2>&1; then
    apt-get update && apt-get install -y gcc
fi
command -v qemu-system-arm >/dev/null 2>&1 || fail "qemu-system-arm is not installed and could not be installed"
qemu-system-arm --version | head -1
LLVM_BIN="$(rustc --print sysroot)/lib/rustlib/$(rustc -vV | sed -n 's/^host: //p')/bin"
for tool in llvm-size llvm-nm llvm-objdump; do
    [ -x "$LLVM_BIN/$tool" ] || fail "$tool not found in $LLVM_BIN (rustup component add llvm-tools)"
done

QEMU=(qemu-system-arm -cpu cortex-m4 -machine mps2-an386 -nographic
      -semihosting-config enable=on,target=native)

step "build the image (libm, the default maths), and lint it for the target"
cargo build -p firmware-mcu --target "$TARGET" --profile mcu
cp "$ELF" "$OUT/firmware-mcu-libm.elf"
cargo clippy -p firmware-mcu --target "$TARGET" --profile mcu -- -D warnings

step "run it through the cargo runner (.cargo/config.toml): exit status 0 and END ok"
timeout 120 cargo run -q -p firmware-mcu --target "$TARGET" --profile mcu > "$OUT/runner.log" \
    || fail "the image exited non-zero under QEMU (see $OUT/runner.log)"
grep -v '^O ' "$OUT/runner.log"
grep -qx 'END ok' "$OUT/runner.log" || fail "the image did not report END ok"

step "build the image with micromath, for the comparison"
cargo build -p firmware-mcu --target "$TARGET" --profile mcu --features micromath
cp "$ELF" "$OUT/firmware-mcu-micromath.elf"

# The insn_probe plugin, built for the plugin API version this QEMU accepts
# (7.x takes 1; later versions raised the minimum): try each until it loads.
# run_probed ELF TAG: runs ELF under QEMU with the plugin; log in $OUT/TAG.log,
# plugin log in $OUT/TAG.plugin.log; returns QEMU's exit status.
run_probed() {
    local elf=$1 tag=$2 args rc
    args=$("$LLVM_BIN/llvm-nm" "$elf" | awk '
        $3 == "probe_begin" { printf ",begin=0x%s", $1 }
        $3 ~ /^probe_end_/  { l = $3; sub("probe_end_", "", l); printf ",end=0x%s:%s", $1, l }')
    [ -n "$args" ] || fail "no probe symbols in $elf"
    rc=0
    timeout 120 "${QEMU[@]}" -kernel "$elf" -plugin "$OUT/insn_probe.so$args" -d plugin \
        -D "$OUT/$tag.plugin.log" > "$OUT/$tag.log" 2> "$OUT/$tag.stderr" || rc=$?
    return $rc
}

step "build the instruction-count plugin (firmware/mcu/plugin/insn_probe.c)"
plugin_ok=0
for api in 1 2 3 4 5; do
    cc -shared -fPIC -O2 -Wall -Wextra -Werror -fvisibility=hidden -DPROBE_API_VERSION=$api \
        -o "$OUT/insn_probe.so" firmware/mcu/plugin/insn_probe.c
    rc=0
    run_probed "$OUT/firmware-mcu-libm.elf" libm || rc=$?
    if grep -q '^probe ' "$OUT/libm.plugin.log" 2>/dev/null; then
        plugin_ok=1
        echo "plugin API version $api accepted"
        break
    fi
done
[ "$plugin_ok" = 1 ] || { cat "$OUT/libm.stderr" >&2; fail "QEMU did not load the insn_probe plugin"; }

step "run both images under QEMU with the plugin"
[ "$rc" = 0 ] || fail "the libm image exited with status $rc under QEMU (see $OUT/libm.log)"
grep -qx 'END ok' "$OUT/libm.log" || fail "the libm image did not report END ok"
rc=0
run_probed "$OUT/firmware-mcu-micromath.elf" micromath || rc=$?
[ "$rc" = 0 ] || fail "the micromath image exited with status $rc under QEMU (see $OUT/micromath.log)"
grep -qx 'END ok' "$OUT/micromath.log" || fail "the micromath image did not report END ok"
grep -E '^(I|S|K|END)' "$OUT/libm.log"

step "host and target agree (the same tape through the same agent on the host)"
# MCU_HOST_TOOL: the host side already built (tests/check.sh passes the one
# `cargo test --workspace --release` built, so that it is not built twice).
if [ -n "${MCU_HOST_TOOL:-}" ]; then
    MCU="$MCU_HOST_TOOL"
    [ -x "$MCU" ] || fail "MCU_HOST_TOOL=$MCU is not an executable"
else
    cargo build -q -p swarm-tests --release --bin mcu
    MCU="$CARGO_TARGET_DIR/release/mcu"
fi
"$MCU" compare "$OUT/libm.log"
echo "-- micromath image against the libm host (informative):"
"$MCU" compare "$OUT/micromath.log" --approx

step "budgets (mcu profile image, libm)"
"$LLVM_BIN/llvm-size" -A "$OUT/firmware-mcu-libm.elf" > "$OUT/libm.size"
"$LLVM_BIN/llvm-nm" -C "$OUT/firmware-mcu-libm.elf" > "$OUT/libm.nm"
"$LLVM_BIN/llvm-objdump" -d -C "$OUT/firmware-mcu-libm.elf" > "$OUT/libm.objdump"
"$MCU" budgets --size "$OUT/libm.size" --nm "$OUT/libm.nm" --objdump "$OUT/libm.objdump" \
    --log "$OUT/libm.log" --plugin "$OUT/libm.plugin.log"

step "maths: libm against micromath"
"$MCU" maths "$OUT/libm.plugin.log" "$OUT/micromath.plugin.log"
"$LLVM_BIN/llvm-size" -A "$OUT/firmware-mcu-micromath.elf" > "$OUT/micromath.size"
echo "micromath image flash: $(awk '$1 ~ /^\.(vector_table|text|rodata|data)$/ { s += $2 } END { print s }' \
    "$OUT/micromath.size") B"

printf '\nmcu: all checks passed in %d s\n' "$(( $(date +%s) - started_s ))"
