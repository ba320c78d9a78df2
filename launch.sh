#!/usr/bin/env bash
# Runs one pipeline: recorder, estimator, compensator, supervisor and sensor-sim as separate processes under
# one iceoryx2 prefix, waits for the scenario to end, stops everything cleanly and prints a summary.
#
#   ./launch.sh [--scenario FILE] [--out DIR] [--prefix P] [--busy-poll] [--speed S]
#               [--no-respawn] [--max-restarts N] [--no-build] [--resume]
#               [--kill NAME@SECONDS]... [--stall NAME@SECONDS:DURATION]... [--fault PARAM@AT_S:STEP[:RAMP_PER_S[:UNTIL_S]]]...
#
# A run directory that holds an earlier run is cleared first, unless --resume continues it from its checkpoints.
# --kill/--stall times are wall seconds after sensor-sim starts publishing. --fault adds a [[fault]] entry to
# (a copy of) the scenario. While it runs, DIR/pids/NAME.pid holds each process's pid. A process that exits
# with an error or dies is respawned with a backing-off delay (0.2 s doubling to 5 s, at most --max-restarts
# times); each restart is logged and listed in DIR/restarts.json. Ctrl-C stops all of them cleanly.
# Shutdown escalates SIGINT, then SIGTERM, then SIGKILL, 5 s apart.
set -uo pipefail

ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
SCENARIO="$ROOT/scenarios/default.toml"
OUT=""
PREFIX=""
BUSY_POLL=""
SPEED=""
RESPAWN=1
MAX_RESTARTS=5
BUILD=1
RESUME=0
KILLS=()
STALLS=()
FAULTS=()
PROCESSES=(recorder estimator compensator supervisor sensor-sim)

die() { echo "launch.sh: $*" >&2; exit 2; }
say() { echo "launch.sh: $*" >&2; }

while [[ $# -gt 0 ]]; do
  case "$1" in
    --scenario) SCENARIO=${2:?--scenario needs a file}; shift 2 ;;
    --out) OUT=${2:?--out needs a directory}; shift 2 ;;
    --prefix) PREFIX=${2:?--prefix needs a value}; shift 2 ;;
    --busy-poll) BUSY_POLL="--busy-poll"; shift ;;
    --speed) SPEED=${2:?--speed needs a value}; shift 2 ;;
    --no-respawn) RESPAWN=0; shift ;;
    --max-restarts) MAX_RESTARTS=${2:?--max-restarts needs a number}; shift 2 ;;
    --no-build) BUILD=0; shift ;;
    --resume) RESUME=1; shift ;;
    --kill) KILLS+=("${2:?--kill needs NAME@SECONDS}"); shift 2 ;;
    --stall) STALLS+=("${2:?--stall needs NAME@SECONDS:DURATION}"); shift 2 ;;
    --fault) FAULTS+=("${2:?--fault needs PARAM@AT_S:STEP[:RAMP[:UNTIL]]}"); shift 2 ;;
    -h|--help) sed -n '2,14p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) die "unknown option '$1' (see --help)" ;;
  esac
done

[[ -f "$SCENARIO" ]] || die "scenario file '$SCENARIO' does not exist"
[[ "$MAX_RESTARTS" =~ ^[0-9]+$ ]] || die "--max-restarts '$MAX_RESTARTS' is not a number"
[[ -z "$OUT" ]] && OUT="$ROOT/runs/$(basename "$SCENARIO" .toml)-$(date +%Y%m%d-%H%M%S)"
[[ -z "$PREFIX" ]] && PREFIX="selforg-$$"
for spec in "${KILLS[@]}"; do [[ "$spec" =~ ^[a-z-]+@[0-9.]+$ ]] || die "--kill '$spec': expected NAME@SECONDS"; done
for spec in "${STALLS[@]}"; do [[ "$spec" =~ ^[a-z-]+@[0-9.]+:[0-9.]+$ ]] || die "--stall '$spec': expected NAME@SECONDS:DURATION"; done

# SELFORG_BIN_DIR picks other binaries (the tests use those of their own build profile).
BIN="${SELFORG_BIN_DIR:-$ROOT/target/release}"
if [[ $BUILD -eq 1 && -z "${SELFORG_BIN_DIR:-}" ]]; then
  (cd "$ROOT" && cargo build --release --quiet --bins) || die "build failed"
fi
for name in "${PROCESSES[@]}" selforg-bus; do
  [[ -x "$BIN/$name" ]] || die "$BIN/$name is missing: build with 'cargo build --release' or drop --no-build"
done

mkdir -p "$OUT"/{pids,logs,checkpoints,latency,records,stats} || die "cannot create run directory '$OUT'"
OUT=$(cd "$OUT" && pwd)
if [[ -n "$(ls "$OUT/pids" 2>/dev/null)" ]]; then
  die "'$OUT' has pid files in $OUT/pids: another launch.sh may be running there (remove them if not)"
fi
if [[ $RESUME -eq 0 ]]; then
  rm -rf "$OUT"/{checkpoints,latency,records,stats,logs}/* "$OUT"/summary.json "$OUT"/*.svg "$OUT"/faults.jsonl
fi
rm -f "$OUT/.stopping" "$OUT/restarts.log"
echo "[]" > "$OUT/restarts.json"

# The scenario the processes read: the given one, plus any --fault entries.
RUN_SCENARIO="$OUT/scenario.toml"
"$BIN/sensor-sim" check --scenario "$SCENARIO" >/dev/null || die "scenario rejected (see the line above)"
cp "$SCENARIO" "$RUN_SCENARIO" || die "cannot copy '$SCENARIO'"
for spec in "${FAULTS[@]}"; do
  IFS='@:' read -r param at step ramp until <<< "$spec"
  [[ -n "$param" && -n "$at" && -n "$step" ]] || die "--fault '$spec': expected PARAM@AT_S:STEP[:RAMP_PER_S[:UNTIL_S]]"
  {
    echo ""
    echo "[[fault]]   # from launch.sh --fault $spec"
    echo "at_s = $at"
    echo "param = \"$param\""
    echo "step = $step"
    [[ -n "${ramp:-}" ]] && echo "ramp_per_s = $ramp"
    [[ -n "${until:-}" ]] && echo "until_s = $until"
  } >> "$RUN_SCENARIO"
done
"$BIN/sensor-sim" check --scenario "$RUN_SCENARIO" >/dev/null || die "scenario with the --fault entries rejected (see the line above)"

export SELFORG_PREFIX="$PREFIX" SELFORG_RUN_DIR="$OUT" SELFORG_SCENARIO="$RUN_SCENARIO"
"$BIN/selforg-bus" cleanup --prefix "$PREFIX" >/dev/null 2>&1 || true

record_restart() { # name exit_code count
  echo "$(date -u +%Y-%m-%dT%H:%M:%S.%3NZ) $1 $2 $3" >> "$OUT/restarts.log"
  awk 'BEGIN { printf "[" } { if (NR > 1) printf ","; printf "\n  {\"time\": \"%s\", \"process\": \"%s\", \"exit_code\": %s, \"restart\": %s}", $1, $2, $3, $4 } END { print "\n]" }' \
    "$OUT/restarts.log" > "$OUT/restarts.json.tmp" && mv "$OUT/restarts.json.tmp" "$OUT/restarts.json"
}

# keep NAME CMD...: runs CMD, respawning it with backoff when it fails or dies, until the run stops.
keep() {
  local name=$1; shift
  local restarts=0 delay=0.2 rc
  while :; do
    "$@" >> "$OUT/logs/$name.log" 2>&1 &
    local pid=$!
    echo "$pid" > "$OUT/pids/$name.pid"
    wait "$pid"; rc=$?
    rm -f "$OUT/pids/$name.pid"
    [[ -e "$OUT/.stopping" || $rc -eq 0 || $RESPAWN -eq 0 ]] && break
    if (( restarts >= MAX_RESTARTS )); then
      say "$name exited with code $rc; not respawned: $restarts restarts already (--max-restarts $MAX_RESTARTS)"
      break
    fi
    restarts=$((restarts + 1))
    record_restart "$name" "$rc" "$restarts"
    say "$name exited with code $rc; respawning in ${delay}s (restart $restarts)"
    sleep "$delay"
    [[ -e "$OUT/.stopping" ]] && break
    delay=$(awk -v d="$delay" 'BEGIN { d *= 2; if (d > 5) d = 5; print d }')
  done
}

pid_of() { cat "$OUT/pids/$1.pid" 2>/dev/null; }

KEEPERS=()
start() { # name args...
  local name=$1; shift
  keep "$name" "$BIN/$name" "$@" &
  KEEPERS+=($!)
}

signal_all() { # SIGNAL names...
  local sig=$1; shift
  for name in "$@"; do
    local pid; pid=$(pid_of "$name")
    [[ -n "$pid" ]] && kill "-$sig" "$pid" 2>/dev/null
  done
}

running() { # names... -> prints those still running
  for name in "$@"; do
    local pid; pid=$(pid_of "$name")
    [[ -n "$pid" ]] && kill -0 "$pid" 2>/dev/null && echo "$name"
  done
}

wait_gone() { # seconds names...
  local deadline=$(( $(date +%s%N) + ${1%.*} * 1000000000 )); shift
  while [[ -n "$(running "$@")" && $(date +%s%N) -lt $deadline ]]; do sleep 0.05; done
  [[ -z "$(running "$@")" ]]
}

stop_all() {
  touch "$OUT/.stopping"
  local names=("${PROCESSES[@]}")
  for sig in INT TERM KILL; do
    local alive; alive=($(running "${names[@]}"))
    [[ ${#alive[@]} -eq 0 ]] && break
    [[ $sig != INT ]] && say "still running after SIG$prev: ${alive[*]}; sending SIG$sig"
    signal_all "$sig" "${alive[@]}"
    local prev=$sig
    wait_gone 5 "${alive[@]}" && break
  done
  # Keepers exit once their child is gone.
  for k in "${KEEPERS[@]}"; do wait "$k" 2>/dev/null; done
}

on_interrupt() {
  say "interrupted: stopping all processes"
  stop_all
  "$BIN/selforg-bus" cleanup --prefix "$PREFIX" >/dev/null 2>&1 || true
  "$BIN/selforg-bus" release --prefix "$PREFIX" >/dev/null 2>&1 || true
  exit 130
}
trap on_interrupt INT TERM

START_NS=$(date +%s%N)
say "run directory $OUT, prefix $PREFIX, scenario $SCENARIO"
# Consumers first, so the sensor finds its subscribers; the sensor waits for the three raw subscribers.
start recorder run $BUSY_POLL
start estimator run $BUSY_POLL
start compensator run $BUSY_POLL
start supervisor run $BUSY_POLL
start sensor-sim run $BUSY_POLL ${SPEED:+--speed "$SPEED"}

# Scheduled fault injection (wall seconds after start).
inject() {
  local kind=$1 spec=$2 name at dur
  name=${spec%%@*}; at=${spec#*@}; dur=""
  if [[ $kind == stall ]]; then dur=${at#*:}; at=${at%%:*}; fi
  sleep "$at"
  local pid; pid=$(pid_of "$name")
  [[ -z "$pid" ]] && { say "fault: $name is not running at ${at}s; nothing injected"; return; }
  local stamp; stamp=$(date -u +%Y-%m-%dT%H:%M:%S.%3NZ)
  if [[ $kind == kill ]]; then
    kill -KILL "$pid" && say "fault: SIGKILL $name (pid $pid) at ${at}s"
    echo "{\"time\": \"$stamp\", \"kind\": \"kill\", \"process\": \"$name\", \"pid\": $pid, \"at_wall_s\": $at}" >> "$OUT/faults.jsonl"
  else
    kill -STOP "$pid" && say "fault: SIGSTOP $name (pid $pid) at ${at}s for ${dur}s"
    echo "{\"time\": \"$stamp\", \"kind\": \"stall\", \"process\": \"$name\", \"pid\": $pid, \"at_wall_s\": $at, \"duration_s\": $dur}" >> "$OUT/faults.jsonl"
    sleep "$dur"; kill -CONT "$pid" 2>/dev/null
  fi
}
INJECTORS=()
for spec in "${KILLS[@]}"; do inject kill "$spec" & INJECTORS+=($!); done
for spec in "${STALLS[@]}"; do inject stall "$spec" & INJECTORS+=($!); done

# The run ends when the recorder has everything (it exits by itself) or the sensor and recorder are gone.
while [[ -n "$(running recorder)" || -e "$OUT/pids/recorder.pid" ]]; do sleep 0.1; done
for i in "${INJECTORS[@]}"; do kill "$i" 2>/dev/null; done
stop_all
"$BIN/selforg-bus" cleanup --prefix "$PREFIX" >/dev/null 2>&1 || true
# The prefix's global management file outlives its nodes by design; with a prefix per run, release it.
"$BIN/selforg-bus" release --prefix "$PREFIX" >/dev/null 2>&1 || true
WALL_S=$(awk -v a="$START_NS" -v b="$(date +%s%N)" 'BEGIN { printf "%.1f", (b - a) / 1e9 }')

LEFT=$("$BIN/selforg-bus" entries --prefix "$PREFIX" 2>/dev/null | grep -v global_mgmt | wc -l)
if [[ -f "$OUT/summary.json" ]]; then
  "$BIN/recorder" report --run-dir "$OUT" 2>/dev/null || cat "$OUT/summary.json"
else
  say "no summary.json was written (see $OUT/logs/recorder.log)"
fi
say "done in ${WALL_S}s; run directory $OUT; shared-memory entries left for prefix $PREFIX: $LEFT"
[[ -f "$OUT/summary.json" ]]
