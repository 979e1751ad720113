#!/usr/bin/env bash
# The browser viewer in headless Chromium, on a real 200 s, 48-robot paper-sim2 run.
#
# Installs Debian's chromium when it is missing, and fails (never skips) when it
# cannot run it. Checks:
#   - viewer.html is under 5 MB;
#   - opened with ?t=50, ?frame=123 and ?t=-3, the DOM after load (#status) shows
#     the asked frame and time, 48 robots drawn, and as many frozen robots as
#     trace.csv has at that frame;
#   - at ?t=3 as many swaps flash as events.csv has in the last 1.5 s;
#   - ?play=1 plays (virtual time): the frame moves on;
#   - a screenshot at ?t=50 (1200x900) is a PNG. It is the test artifact: its
#     path is printed at the end.
#
# Usage: host-sim/tests/viewer-chromium.sh            (from anywhere)
# Env:   OUT (default out/viewer-test), CHROMIUM (default: chromium on PATH),
#        HOST_SIM (a built host-sim binary; default: cargo run --release -p host-sim).
set -euo pipefail
cd "$(dirname "$0")/../.."

fail() { echo "viewer-chromium: FAIL: $*" >&2; exit 1; }

chromium_bin="${CHROMIUM:-$(command -v chromium || command -v chromium-browser || true)}"
if [ -z "$chromium_bin" ]; then
    echo "viewer-chromium: installing chromium (apt-get)"
    if [ "$(id -u)" = 0 ]; then sudo=""; else sudo="sudo"; fi
    $sudo apt-get update -qq || fail "apt-get update failed"
    DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq chromium >/dev/null || fail "apt-get install chromium failed"
    chromium_bin="$(command -v chromium || true)"
    [ -n "$chromium_bin" ] || fail "chromium is still not on PATH after installing it"
fi
echo "viewer-chromium: using $chromium_bin ($("$chromium_bin" --version 2>/dev/null | tail -n 1))"

out="${OUT:-out/viewer-test}"
rm -rf "$out"
mkdir -p "$out"
out="$(cd "$out" && pwd)"
run="$out/run"

host_sim() {
    if [ -n "${HOST_SIM:-}" ]; then "$HOST_SIM" "$@"; else cargo run --quiet --release -p host-sim -- "$@"; fi
}

host_sim run scenarios/paper-sim2.toml --quiet --out "$run" \
    || fail "host-sim run failed"
# Read only a folder whose summary.json vouches for its files.
host_sim verify "$run" || fail "$run is not a complete run"
html="$run/viewer.html"
[ -f "$html" ] || fail "$html was not written"
bytes=$(wc -c <"$html")
echo "viewer-chromium: $html is $bytes bytes"
[ "$bytes" -lt 5000000 ] || fail "viewer.html is $bytes bytes, limit 5000000"

profile="$(mktemp -d)"
trap 'rm -rf "$profile"' EXIT
chrome() {
    timeout 120 "$chromium_bin" --headless --no-sandbox --disable-gpu --disable-background-networking \
        --disable-component-update --disable-sync --no-first-run --hide-scrollbars \
        --user-data-dir="$profile" "$@" 2>>"$out/chromium.log"
}

# attr DOMFILE NAME: the value of data-NAME on #status.
attr() {
    grep -o '<div id="status"[^>]*>' "$1" | grep -o " data-$2=\"[^\"]*\"" | sed 's/.*="\(.*\)"/\1/'
}

# check QUERY FRAME TIME: open viewer.html?QUERY and compare #status.
check() {
    local q="$1" frame="$2" t="$3" dom="$out/dom-${1//[^a-z0-9]/_}.html"
    chrome --dump-dom "file://$html?$q" >"$dom" || fail "chromium --dump-dom ?$q failed (see $out/chromium.log)"
    grep -q '<div id="status"' "$dom" || fail "?$q: no #status in the dumped DOM ($dom)"
    local want_frozen
    want_frozen=$(awk -F, -v t="$t" 'NR > 1 && $1 == t && $12 == 1' "$run/trace.csv" | wc -l)
    local got_frame got_t got_robots got_frozen
    got_frame=$(attr "$dom" frame)
    got_t=$(attr "$dom" t)
    got_robots=$(attr "$dom" robots)
    got_frozen=$(attr "$dom" frozen)
    [ "$got_frame" = "$frame" ] || fail "?$q: frame $got_frame, expected $frame"
    [ "$got_t" = "$t" ] || fail "?$q: t $got_t, expected $t"
    [ "$got_robots" = 48 ] || fail "?$q: $got_robots robots drawn, expected 48"
    [ "$got_frozen" = "$want_frozen" ] || fail "?$q: $got_frozen frozen, trace.csv has $want_frozen"
    echo "viewer-chromium: ok ?$q -> frame $got_frame, t = $got_t s, $got_robots robots drawn, $got_frozen frozen"
}

check "t=50" 500 50.00
check "frame=123" 123 12.30
check "t=-3" 0 0.00

# Swaps flash for 1.5 s after their commit: at t = 3 s, those committed in [1.5 s, 3 s].
dom="$out/dom-t_3.html"
chrome --dump-dom "file://$html?t=3" >"$dom" || fail "chromium --dump-dom ?t=3 failed"
want=$(awk -F, 'NR > 1 && $2 == "swap" && 3.0 - $1 >= 0 && 3.0 - $1 <= 1.5' "$run/events.csv" | wc -l)
got=$(attr "$dom" flashing)
[ "$want" -gt 0 ] || fail "events.csv has no swap in [1.5 s, 3 s]; the check needs one"
[ "$got" = "$want" ] || fail "?t=3: $got swaps flashing, events.csv has $want"
echo "viewer-chromium: ok ?t=3 -> $got swaps flashing"

# Play: with virtual time the clock runs and the frame moves on from t = 10 s (frame 100).
dom="$out/dom-play.html"
chrome --virtual-time-budget=2000 --dump-dom "file://$html?t=10&play=1&speed=10" >"$dom" \
    || fail "chromium --dump-dom ?play=1 failed"
[ "$(attr "$dom" playing)" = 1 ] || fail "?play=1: not playing"
[ "$(attr "$dom" frame)" -gt 100 ] || fail "?play=1: frame $(attr "$dom" frame) did not advance past 100"
echo "viewer-chromium: ok ?t=10&play=1 -> playing, frame $(attr "$dom" frame)"

shot="$out/viewer-t50.png"
chrome --window-size=1200,900 --screenshot="$shot" "file://$html?t=50" >/dev/null \
    || fail "chromium --screenshot failed (see $out/chromium.log)"
[ -s "$shot" ] || fail "no screenshot at $shot"
[ "$(head -c 4 "$shot" | od -An -tx1 | tr -d ' \n')" = "89504e47" ] || fail "$shot is not a PNG"
echo "viewer-chromium: screenshot $shot"
echo "viewer-chromium: 7 passed, 0 failed"
