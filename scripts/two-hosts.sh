#!/usr/bin/env bash
# Two hosts on one machine: the pipeline split over two network namespaces joined by a veth pair, bridged
# over zenoh (crate `bridge`). Host A runs sensor-sim, estimator, compensator, recorder and a bridge; host B
# the supervisor and a bridge. Each host has its own iceoryx2 prefix and its own iceoryx2 root path (its
# working directory holds config/iceoryx2.toml with `global.root-path`), so the two cannot meet through
# /dev/shm or /tmp: the only way between them is the veth link.
#
#   scripts/two-hosts.sh [--scenario FILE] [--out DIR] [--speed S] [--link-down AT_S:FOR_S] [--kill-b AT_S[:BACK_S]]
#                        [--lease-ms MS] [--no-build]
#
#   --link-down AT_S:FOR_S   `ip link set … down` on A's end of the link AT_S wall seconds after A started, up
#                            again FOR_S later
#   --kill-b AT_S[:BACK_S]   SIGKILL every process of host B at AT_S; with BACK_S start host B again (resuming
#                            its run directory) BACK_S later
#
# DIR (default runs/two-hosts-DATE) is host A's run directory: DIR/summary.json as a one-host run leaves it,
# plus `bridge` (both bridges' counters and per-service latency; `bridge merge`); host B's run directory is
# copied back to DIR/hosts/b at the end (as one would scp it from a second machine); DIR/two-hosts.json says
# what the script did (namespaces, addresses, prefixes, faults, exit codes, shared memory left). Namespaces,
# veth pair and the per-host directories are removed on exit, whatever happens.
#
# Across two real machines: run on each the same pieces with real addresses (see docs/two-hosts.md).
set -euo pipefail

ROOT=$(cd "$(dirname "$0")/.." && pwd)
SCENARIO=$ROOT/scenarios/default.toml
OUT=""
SPEED=""
LINK_DOWN=""
KILL_B=""
LEASE_MS=1000
BUILD=1
while [ $# -gt 0 ]; do
    case "$1" in
        --scenario) SCENARIO=$2; shift 2 ;;
        --out) OUT=$2; shift 2 ;;
        --speed) SPEED=$2; shift 2 ;;
        --link-down) LINK_DOWN=$2; shift 2 ;;
        --kill-b) KILL_B=$2; shift 2 ;;
        --lease-ms) LEASE_MS=$2; shift 2 ;;
        --no-build) BUILD=0; shift ;;
        -h|--help) sed -n '2,24p' "$0"; exit 0 ;;
        *) echo "two-hosts.sh: unknown option '$1' (see --help)" >&2; exit 2 ;;
    esac
done
[ -f "$SCENARIO" ] || { echo "two-hosts.sh: --scenario $SCENARIO: no such file" >&2; exit 2; }
[ "$(id -u)" = 0 ] || { echo "two-hosts.sh: network namespaces need root" >&2; exit 2; }
IP=$(command -v ip || echo /usr/sbin/ip)
SCENARIO=$(cd "$(dirname "$SCENARIO")" && pwd)/$(basename "$SCENARIO")
[ -n "$OUT" ] || OUT=$ROOT/runs/two-hosts-$(date -u +%Y%m%dT%H%M%SZ)
mkdir -p "$OUT"
OUT=$(cd "$OUT" && pwd)

if [ -n "${SELFORG_BIN_DIR:-}" ]; then
    BIN=$SELFORG_BIN_DIR
else
    BIN=${CARGO_TARGET_DIR:-$ROOT/target}/release
    if [ "$BUILD" = 1 ]; then
        (cd "$ROOT" && cargo build --release --quiet --bins)
    fi
fi
for b in selforg bridge supervisor recorder selforg-bus; do
    [ -x "$BIN/$b" ] || { echo "two-hosts.sh: $BIN/$b is missing (build with cargo build --release --bins)" >&2; exit 2; }
done

# Unique per run: namespaces, veth names (<= 15 characters), a /30 in 10.(200+a).b.0, prefixes.
ID=$$
NS_A=selforg-a-$ID
NS_B=selforg-b-$ID
VETH_A=soa$ID
VETH_B=sob$ID
NET=10.$((200 + (ID / 250) % 50)).$((ID % 250))
ADDR_A=$NET.1
ADDR_B=$NET.2
PORT=7447
PREFIX_A=${SELFORG_PREFIX_A:-th-a-$ID}
PREFIX_B=${SELFORG_PREFIX_B:-th-b-$ID}
LINK=th$ID
WORK=$(mktemp -d /tmp/selforg-two-hosts.XXXXXX)
RUN_B=$WORK/b/run
PIDS=()

cleanup_prefix() { # $1 host dir, $2 prefix: what a SIGKILLed host left, then iceoryx2's node counter
    (cd "$1" && "$BIN/selforg-bus" cleanup --prefix "$2" >/dev/null 2>&1; "$BIN/selforg-bus" release --prefix "$2" >/dev/null 2>&1) || true
}
teardown() {
    local rc=$?
    for p in "${PIDS[@]:-}"; do [ -n "$p" ] && kill -INT "$p" 2>/dev/null || true; done
    sleep 0.2
    for ns in "$NS_A" "$NS_B"; do
        for p in $("$IP" netns pids "$ns" 2>/dev/null); do kill -KILL "$p" 2>/dev/null || true; done
    done
    cleanup_prefix "$WORK/a" "$PREFIX_A"
    cleanup_prefix "$WORK/b" "$PREFIX_B"
    "$IP" netns del "$NS_A" 2>/dev/null || true
    "$IP" netns del "$NS_B" 2>/dev/null || true
    rm -rf "$WORK"
    exit $rc
}
trap teardown EXIT
trap 'exit 130' INT
trap 'exit 143' TERM

"$IP" netns add "$NS_A"
"$IP" netns add "$NS_B"
"$IP" link add "$VETH_A" type veth peer name "$VETH_B"
"$IP" link set "$VETH_A" netns "$NS_A"
"$IP" link set "$VETH_B" netns "$NS_B"
"$IP" -n "$NS_A" addr add "$ADDR_A/30" dev "$VETH_A"
"$IP" -n "$NS_B" addr add "$ADDR_B/30" dev "$VETH_B"
for ns in "$NS_A" "$NS_B"; do "$IP" -n "$ns" link set lo up; done
"$IP" -n "$NS_A" link set "$VETH_A" up
"$IP" -n "$NS_B" link set "$VETH_B" up

# Each host's working directory: its iceoryx2 config (root path) in config/iceoryx2.toml, read by every
# process started there (iceoryx2 looks at ./config/iceoryx2.toml first).
for h in a b; do
    mkdir -p "$WORK/$h/config" "$WORK/$h/iox2"
    printf '[global]\nroot-path = "%s/"\n' "$WORK/$h/iox2" > "$WORK/$h/config/iceoryx2.toml"
done

speed_args=()
[ -n "$SPEED" ] && speed_args=(--speed "$SPEED")

start_host() { # $1 a|b, $2 namespace, $3 prefix, $4 run dir, $5 pipeline, $6 listen, $7 connect, $8 peer, rest: extra
    local h=$1 ns=$2 prefix=$3 dir=$4 pipeline=$5 listen=$6 connect=$7 peer=$8
    shift 8
    mkdir -p "$dir"
    (cd "$WORK/$h" && exec "$IP" netns exec "$ns" env SELFORG_ROOT="$ROOT" SELFORG_BIN_DIR="$BIN" \
        SELFORG_BRIDGE_HOST="$h" SELFORG_BRIDGE_PEER="$peer" SELFORG_BRIDGE_LINK="$LINK" \
        SELFORG_BRIDGE_LISTEN="$listen" SELFORG_BRIDGE_CONNECT="$connect" SELFORG_BRIDGE_LEASE_MS="$LEASE_MS" \
        "$BIN/selforg" launch --pipeline "$pipeline" --scenario "$SCENARIO" --out "$dir" --prefix "$prefix" \
        --progress never "${speed_args[@]}" "$@") >>"$WORK/launcher-$h.log" 2>&1 &
    LAST_PID=$!
}

wait_file() { # $1 file, $2 seconds, $3 pid that must stay alive meanwhile
    local n=0
    while [ ! -e "$1" ]; do
        kill -0 "$3" 2>/dev/null || return 1
        n=$((n + 1))
        [ $n -gt $(($2 * 20)) ] && return 1
        sleep 0.05
    done
}

start_b() { # $@: extra launcher options
    start_host b "$NS_B" "$PREFIX_B" "$RUN_B" "$ROOT/pipelines/two-hosts-b.toml" "tcp/$ADDR_B:$PORT" "" a "$@"
    PID_B=$LAST_PID
    PIDS+=("$PID_B")
    wait_file "$RUN_B/status/bridge.json" 30 "$PID_B" || { echo "two-hosts.sh: host B's bridge did not come up (see $WORK/launcher-b.log)" >&2; cat "$WORK/launcher-b.log" "$RUN_B/logs/bridge.log" >&2; exit 1; }
}

t0=$(date +%s.%N)
start_b
# Host B is listening; host A connects to it (and listens too, so either side may reconnect).
start_host a "$NS_A" "$PREFIX_A" "$OUT" "$ROOT/pipelines/two-hosts-a.toml" "tcp/$ADDR_A:$PORT" "tcp/$ADDR_B:$PORT" b
PID_A=$LAST_PID
PIDS+=("$PID_A")
started_a=$(date +%s.%N)

if [ -n "$LINK_DOWN" ]; then
    at=${LINK_DOWN%%:*}; for_s=${LINK_DOWN#*:}
    (sleep "$at"; "$IP" -n "$NS_A" link set "$VETH_A" down; echo "link-down $(date +%s.%N)" >> "$WORK/events";
     sleep "$for_s"; "$IP" -n "$NS_A" link set "$VETH_A" up; echo "link-up $(date +%s.%N)" >> "$WORK/events") &
    PIDS+=("$!")
fi
if [ -n "$KILL_B" ]; then
    at=${KILL_B%%:*}; back=""; [ "$KILL_B" != "$at" ] && back=${KILL_B#*:}
    (sleep "$at"; for p in $("$IP" netns pids "$NS_B"); do kill -KILL "$p" 2>/dev/null || true; done
     echo "kill-b $(date +%s.%N)" >> "$WORK/events"
     if [ -n "$back" ]; then sleep "$back"; echo "restart-b $(date +%s.%N)" >> "$WORK/events"; fi) &
    killer=$!
    PIDS+=("$killer")
fi

# Host B restarted after a kill: started from this shell (the killer only signals when).
if [ -n "$KILL_B" ] && [ "$KILL_B" != "${KILL_B%%:*}" ]; then
    wait "$killer" || true
    wait "$PID_B" 2>/dev/null || true
    rm -f "$RUN_B"/pids/*.pid
    cleanup_prefix "$WORK/b" "$PREFIX_B"
    start_b --resume
fi

rc_a=0
wait "$PID_A" || rc_a=$?
ended_a=$(date +%s.%N)
# Host B ends when A's bridge says bye; give it a moment, then stop it.
rc_b=0
for _ in $(seq 1 100); do kill -0 "$PID_B" 2>/dev/null || break; sleep 0.1; done
if kill -0 "$PID_B" 2>/dev/null; then
    kill -INT "$PID_B" 2>/dev/null || true
    for p in $("$IP" netns pids "$NS_B"); do kill -INT "$p" 2>/dev/null || true; done
fi
wait "$PID_B" || rc_b=$?
wait 2>/dev/null || true

# What each host left in shared memory and under its root path (nothing, after a clean run).
shm_left() { # $1 prefix, $2 root
    { ls /dev/shm 2>/dev/null | grep "^$1_" | grep -v 'global_mgmt$' || true
      find "$2" -name "$1_*" 2>/dev/null || true; } | sort
}
cleanup_prefix "$WORK/a" "$PREFIX_A"
cleanup_prefix "$WORK/b" "$PREFIX_B"
left_a=$(shm_left "$PREFIX_A" "$WORK/a/iox2")
left_b=$(shm_left "$PREFIX_B" "$WORK/b/iox2")

mkdir -p "$OUT/hosts"
rm -rf "$OUT/hosts/b"
cp -a "$RUN_B" "$OUT/hosts/b"
cp "$WORK/launcher-a.log" "$OUT/logs/launcher.log" 2>/dev/null || true
cp "$WORK/launcher-b.log" "$OUT/hosts/b/logs/launcher.log" 2>/dev/null || true
merged=0
if [ -f "$OUT/summary.json" ]; then
    "$BIN/bridge" merge --run-dir "$OUT" --host a --peer-run-dir "b=$OUT/hosts/b" >/dev/null && merged=1
    "$BIN/recorder" plot --run-dir "$OUT" --scenario "$OUT/scenario.toml" >/dev/null 2>&1 || true
fi

json_list() { local first=1; printf '['; while IFS= read -r l; do [ -z "$l" ] && continue; [ $first = 1 ] || printf ','; first=0; printf '"%s"' "$l"; done; printf ']'; }
events_json=$( [ -f "$WORK/events" ] && awk -v t0="$started_a" '{printf "%s{\"event\":\"%s\",\"after_start_s\":%.3f}", (NR>1?",":""), $1, $2 - t0}' "$WORK/events" || true)
cat > "$OUT/two-hosts.json" <<EOF
{
  "namespaces": ["$NS_A", "$NS_B"],
  "addresses": {"a": "$ADDR_A", "b": "$ADDR_B"},
  "endpoints": {"a": "tcp/$ADDR_A:$PORT", "b": "tcp/$ADDR_B:$PORT"},
  "prefixes": {"a": "$PREFIX_A", "b": "$PREFIX_B"},
  "iceoryx2_root_paths": {"a": "$WORK/a/iox2/", "b": "$WORK/b/iox2/"},
  "link": "$LINK",
  "lease_ms": $LEASE_MS,
  "events": [${events_json}],
  "exit_codes": {"a": $rc_a, "b": $rc_b},
  "wall_s": {"b_started_before_a": $(awk -v a="$started_a" -v b="$t0" 'BEGIN{printf "%.3f", a-b}'), "a": $(awk -v a="$ended_a" -v b="$started_a" 'BEGIN{printf "%.3f", a-b}')},
  "merged": $([ $merged = 1 ] && echo true || echo false),
  "shm_left": {"a": $(printf '%s\n' "$left_a" | json_list), "b": $(printf '%s\n' "$left_b" | json_list)}
}
EOF
echo "two-hosts: host A exited $rc_a, host B $rc_b; $OUT/summary.json; $OUT/two-hosts.json"
exit "$rc_a"
