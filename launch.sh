#!/usr/bin/env bash
# Runs one pipeline: recorder, estimator, compensator, supervisor and sensor-sim as separate processes under
# one iceoryx2 prefix, waits for the scenario to end, stops everything cleanly and prints a summary.
#
#   ./launch.sh [--scenario FILE] [--out DIR] [--prefix P] [--busy-poll] [--pin] [--speed S]
#               [--no-respawn] [--max-restarts N] [--stable-s S] [--no-build] [--resume]
#               [--kill NAME@WHEN]... [--stall NAME@WHEN:DURATION_S]... [--fault PARAM@AT_S:STEP[:RAMP_PER_S[:UNTIL_S]]]...
#
# WHEN is one of   SECONDS        wall seconds after sensor-sim published its first sample
#                  sim=SECONDS    once the scenario's simulated time reaches SECONDS (sensor-sim's progress)
#                  cycle-end=N    right after the estimator closed cycle N (its checkpoint changed)
# --kill sends SIGKILL; --stall sends SIGSTOP, then SIGCONT DURATION_S wall seconds later; --fault adds a
# [[fault]] entry (a drift of one sensor parameter) to (a copy of) the scenario. Every option may be repeated.
# A run directory that holds an earlier run is cleared first, unless --resume continues it from its checkpoints.
# A process that exits with an error or dies is respawned after a delay backing off from 0.2 s (doubling, at
# most 5 s; back to 0.2 s after it ran --stable-s seconds, default 10), at most --max-restarts times in all
# (default 5); --no-respawn leaves dead processes dead (for restarting them by hand). Restarts are logged and
# listed in DIR/restarts.json; injected faults and observed recoveries (the respawned process publishing
# again) in DIR/faults.json; both end up in summary.json. While it runs, DIR/pids/NAME.pid holds each pid.
# Ctrl-C stops everything cleanly; shutdown escalates SIGINT, then SIGTERM, then SIGKILL, 5 s apart.
# --pin is the low-latency layout for paced runs: the raw -> nav path (sensor-sim, compensator, recorder) shares
# CPU 0 (its hops never wait for another CPU to wake up), the estimator and the supervisor get the other CPUs
# (needs 2 or more CPUs and taskset). As-fast runs go faster unpinned: the scheduler spreads their load.
set -uo pipefail

ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
SCENARIO="$ROOT/scenarios/default.toml"
OUT=""
PREFIX=""
BUSY_POLL=""
PIN=0
SPEED=""
RESPAWN=1
MAX_RESTARTS=5
STABLE_S=10
BUILD=1
RESUME=0
KILLS=()
STALLS=()
FAULTS=()
PROCESSES=(recorder estimator compensator supervisor sensor-sim)
# The line each process logs after its first publication since it started; recoveries are timed with it.
PUBLISHED_MARK="first sample published since start"

die() { echo "launch.sh: $*" >&2; exit 2; }
say() { echo "launch.sh: $*" >&2; }

while [[ $# -gt 0 ]]; do
  case "$1" in
    --scenario) SCENARIO=${2:?--scenario needs a file}; shift 2 ;;
    --out) OUT=${2:?--out needs a directory}; shift 2 ;;
    --prefix) PREFIX=${2:?--prefix needs a value}; shift 2 ;;
    --busy-poll) BUSY_POLL="--busy-poll"; shift ;;
    --pin) PIN=1; shift ;;
    --speed) SPEED=${2:?--speed needs a value}; shift 2 ;;
    --no-respawn) RESPAWN=0; shift ;;
    --max-restarts) MAX_RESTARTS=${2:?--max-restarts needs a number}; shift 2 ;;
    --stable-s) STABLE_S=${2:?--stable-s needs a number}; shift 2 ;;
    --no-build) BUILD=0; shift ;;
    --resume) RESUME=1; shift ;;
    --kill) KILLS+=("${2:?--kill needs NAME@WHEN}"); shift 2 ;;
    --stall) STALLS+=("${2:?--stall needs NAME@WHEN:DURATION_S}"); shift 2 ;;
    --fault) FAULTS+=("${2:?--fault needs PARAM@AT_S:STEP[:RAMP[:UNTIL]]}"); shift 2 ;;
    -h|--help) sed -n '2,23p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) die "unknown option '$1' (see --help)" ;;
  esac
done

NUMBER='[0-9]+([.][0-9]+)?'
WHEN="($NUMBER|sim=$NUMBER|cycle-end=[0-9]+)"
is_process() { local p; for p in "${PROCESSES[@]}"; do [[ $p == "$1" ]] && return 0; done; return 1; }
[[ -f "$SCENARIO" ]] || die "scenario file '$SCENARIO' does not exist"
[[ "$MAX_RESTARTS" =~ ^[0-9]+$ ]] || die "--max-restarts '$MAX_RESTARTS' is not a number"
[[ "$STABLE_S" =~ ^$NUMBER$ ]] || die "--stable-s '$STABLE_S' is not a number"
[[ -z "$OUT" ]] && OUT="$ROOT/runs/$(basename "$SCENARIO" .toml)-$(date +%Y%m%d-%H%M%S)"
[[ -z "$PREFIX" ]] && PREFIX="selforg-$$"
for spec in "${KILLS[@]}"; do
  [[ "$spec" =~ ^([a-z-]+)@$WHEN$ ]] || die "--kill '$spec': expected NAME@SECONDS, NAME@sim=SECONDS or NAME@cycle-end=N"
  is_process "${BASH_REMATCH[1]}" || die "--kill '$spec': '${BASH_REMATCH[1]}' is not one of ${PROCESSES[*]}"
done
for spec in "${STALLS[@]}"; do
  [[ "$spec" =~ ^([a-z-]+)@$WHEN:$NUMBER$ ]] || die "--stall '$spec': expected NAME@WHEN:DURATION_S (WHEN: SECONDS, sim=SECONDS or cycle-end=N)"
  is_process "${BASH_REMATCH[1]}" || die "--stall '$spec': '${BASH_REMATCH[1]}' is not one of ${PROCESSES[*]}"
done

# --pin: the CPUs of each process (empty: wherever the scheduler puts it).
PATH_CPU=""
OTHER_CPUS=""
if [[ $PIN -eq 1 ]]; then
  command -v taskset >/dev/null || die "--pin needs taskset (util-linux)"
  CPUS=$(nproc)
  (( CPUS >= 2 )) || die "--pin needs 2 or more CPUs; this machine offers $CPUS"
  PATH_CPU=0
  OTHER_CPUS="1-$((CPUS - 1))"
fi
cpus_of() { # name -> CPU list for taskset, or ""
  [[ $PIN -eq 1 ]] || return 0
  case "$1" in
    sensor-sim|compensator|recorder) echo "$PATH_CPU" ;;
    *) echo "$OTHER_CPUS" ;;
  esac
}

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
rm -f "$OUT/.stopping" "$OUT/restarts.log" "$OUT/recoveries.jsonl" "$OUT/faults.json"
echo "[]" > "$OUT/restarts.json"
touch "$OUT/faults.jsonl" "$OUT/recoveries.jsonl"

utc_now() { date -u +%Y-%m-%dT%H:%M:%S.%3NZ; }
now_ns() { date +%s%N; }
seconds_between() { awk -v a="$1" -v b="$2" 'BEGIN { printf "%.3f", (b - a) / 1e9 }'; } # ns ns -> s

# The scenario the processes read: the given one, plus any --fault entries (each also listed as injected).
RUN_SCENARIO="$OUT/scenario.toml"
# The user's file first, so an error names it; then the copy with the --fault entries.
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
# --speed goes into the run's scenario, so every process (not only the sensor) knows the run is paced.
if [[ -n "$SPEED" ]]; then
  [[ "$SPEED" =~ ^[0-9]+([.][0-9]*)?([eE][+-]?[0-9]+)?$ ]] || die "--speed '$SPEED': expected a number >= 0"
  if grep -qE '^[[:space:]]*speed[[:space:]]*=' "$RUN_SCENARIO"; then
    sed -i -E "s/^([[:space:]]*)speed[[:space:]]*=.*/\1speed = $SPEED   # from launch.sh --speed/" "$RUN_SCENARIO"
  else
    sed -i -E "0,/^\[run\]/s//[run]\nspeed = $SPEED   # from launch.sh --speed/" "$RUN_SCENARIO"
  fi
fi
"$BIN/sensor-sim" check --scenario "$RUN_SCENARIO" >/dev/null || die "scenario with the --fault or --speed options rejected (see the line above)"
INDEX=0
for spec in "${FAULTS[@]}"; do
  IFS='@:' read -r param at step ramp until <<< "$spec"
  echo "{\"fault\": $INDEX, \"time\": \"$(utc_now)\", \"kind\": \"drift\", \"param\": \"$param\", \"at_s\": $at, \"step\": $step, \"ramp_per_s\": ${ramp:-0}, \"until_s\": ${until:-null}, \"spec\": \"$spec\"}" >> "$OUT/faults.jsonl"
  INDEX=$((INDEX + 1))
done

export SELFORG_PREFIX="$PREFIX" SELFORG_RUN_DIR="$OUT" SELFORG_SCENARIO="$RUN_SCENARIO"
"$BIN/selforg-bus" cleanup --prefix "$PREFIX" >/dev/null 2>&1 || true
"$BIN/selforg-bus" release --prefix "$PREFIX" >/dev/null 2>&1 || true  # the prefix's global management file (kept by design)

# DIR/faults.json = {"injected": [faults.jsonl], "recoveries": [recoveries.jsonl]}, rewritten by the main loop
# (the only writer) whenever a line was added; the recorder copies it into summary.json.
FAULT_LINES=-1
sync_faults() {
  # Counted with builtins only: this runs ten times a second beside the pipeline (a fork costs ~1 ms of CPU).
  local n=0 f lines
  for f in "$OUT/faults.jsonl" "$OUT/recoveries.jsonl"; do
    [[ -f "$f" ]] || continue
    mapfile -t lines < "$f"
    n=$((n + ${#lines[@]}))
  done
  [[ $n -eq $FAULT_LINES ]] && return
  FAULT_LINES=$n
  {
    echo "{"
    echo "  \"injected\": ["
    awk 'NR > 1 { printf ",\n" } { printf "    %s", $0 } END { if (NR > 0) printf "\n" }' "$OUT/faults.jsonl"
    echo "  ],"
    echo "  \"recoveries\": ["
    awk 'NR > 1 { printf ",\n" } { printf "    %s", $0 } END { if (NR > 0) printf "\n" }' "$OUT/recoveries.jsonl"
    echo "  ]"
    echo "}"
  } > "$OUT/faults.json.tmp" && mv "$OUT/faults.json.tmp" "$OUT/faults.json"
}
sync_faults

record_restart() { # name exit_code count delay_s new_pid
  echo "$(utc_now) $1 $2 $3 $4 $5" >> "$OUT/restarts.log"
  awk 'BEGIN { printf "[" } { if (NR > 1) printf ","; printf "\n  {\"time\": \"%s\", \"process\": \"%s\", \"exit_code\": %s, \"restart\": %s, \"delay_s\": %s, \"pid\": %s}", $1, $2, $3, $4, $5, $6 } END { print "\n]" }' \
    "$OUT/restarts.log" > "$OUT/restarts.json.tmp" && mv "$OUT/restarts.json.tmp" "$OUT/restarts.json"
}

# keep NAME CMD...: runs CMD, respawning it with backoff when it fails or dies, until the run stops.
keep() {
  local name=$1; shift
  local restarts=0 delay=0.2 rc started pending=""
  while :; do
    started=$(now_ns)
    "$@" >> "$OUT/logs/$name.log" 2>&1 &
    local pid=$!
    echo "$pid" > "$OUT/pids/$name.pid"
    [[ -n "$pending" ]] && record_restart "$name" $pending "$pid"
    pending=""
    wait "$pid" 2>/dev/null; rc=$?
    rm -f "$OUT/pids/$name.pid"
    [[ -e "$OUT/.stopping" || $rc -eq 0 ]] && break
    if [[ $RESPAWN -eq 0 ]]; then
      say "$name exited with code $rc; not respawned (--no-respawn)"
      break
    fi
    if (( restarts >= MAX_RESTARTS )); then
      say "$name exited with code $rc; not respawned: $restarts restarts already (--max-restarts $MAX_RESTARTS)"
      break
    fi
    # A process that ran for --stable-s seconds starts the backoff over.
    if awk -v a="$started" -v b="$(now_ns)" -v s="$STABLE_S" 'BEGIN { exit !((b - a) / 1e9 >= s) }'; then delay=0.2; fi
    restarts=$((restarts + 1))
    say "$name exited with code $rc; respawning in ${delay}s (restart $restarts)"
    pending="$rc $restarts $delay"
    sleep "$delay"
    [[ -e "$OUT/.stopping" ]] && break
    delay=$(awk -v d="$delay" 'BEGIN { d *= 2; if (d > 5) d = 5; print d }')
  done
}

pid_of() { cat "$OUT/pids/$1.pid" 2>/dev/null; }

KEEPERS=()
start() { # name args...
  local name=$1 cpus; shift
  cpus=$(cpus_of "$name")
  if [[ -n "$cpus" ]]; then
    keep "$name" taskset -c "$cpus" "$BIN/$name" "$@" &
  else
    keep "$name" "$BIN/$name" "$@" &
  fi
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
  local deadline=$(( $(now_ns) + ${1%.*} * 1000000000 )); shift
  while [[ -n "$(running "$@")" && $(now_ns) -lt $deadline ]]; do sleep 0.05; done
  [[ -z "$(running "$@")" ]]
}

INJECTORS=()
stop_all() {
  touch "$OUT/.stopping"
  for i in "${INJECTORS[@]}"; do kill "$i" 2>/dev/null; done
  local names=("${PROCESSES[@]}")
  # A stalled (SIGSTOPped) process could not act on SIGINT.
  signal_all CONT "${names[@]}"
  local prev=""
  for sig in INT TERM KILL; do
    local alive; alive=($(running "${names[@]}"))
    [[ ${#alive[@]} -eq 0 ]] && break
    [[ $sig != INT ]] && say "still running after SIG$prev: ${alive[*]}; sending SIG$sig"
    signal_all "$sig" "${alive[@]}"
    prev=$sig
    wait_gone 5 "${alive[@]}" && break
  done
  # Keepers exit once their child is gone.
  for k in "${KEEPERS[@]}"; do wait "$k" 2>/dev/null; done
}

on_interrupt() {
  say "interrupted: stopping all processes"
  stop_all
  sync_faults
  "$BIN/selforg-bus" cleanup --prefix "$PREFIX" >/dev/null 2>&1 || true
  "$BIN/selforg-bus" release --prefix "$PREFIX" >/dev/null 2>&1 || true  # the prefix's global management file (kept by design)
  exit 130
}
trap on_interrupt INT TERM

# --- fault injection -------------------------------------------------------------------------------------
# A sleep without a fork per poll: `read -t` on a descriptor that never delivers.
exec {NAP_FD}<> <(:)
nap() { read -r -t "$1" -u "$NAP_FD" _ 2>/dev/null || true; }
stopping() { [[ -e "$OUT/.stopping" ]]; }

# The UTC stamp of the line NAME logged after its first publication as pid PID ("" if not yet).
published_stamp() { # name pid
  local line; line=$(grep -m1 -F "$PUBLISHED_MARK (pid $2)" "$OUT/logs/$1.log" 2>/dev/null) || return 0
  echo "${line%% *}"
}

# Top-level value of KEY in a pretty-printed JSON checkpoint ("" if absent).
checkpoint_value() { # file key
  local text="" re=$'(^|\n)  "'"$2"$'": ([^,\n]*)'
  [[ -f "$1" ]] && read -r -d '' text < "$1"
  [[ $text =~ $re ]] && echo "${BASH_REMATCH[2]}"
}

# Waits until WHEN has come (see the header); returns 1 if the run stops first.
wait_until() { # when
  local when=$1
  case "$when" in
    sim=*)
      local target=${when#sim=} t
      while ! stopping; do
        t=$(checkpoint_value "$OUT/checkpoints/sensor-sim.json" next_t_s)
        [[ -n "$t" ]] && awk -v t="$t" -v x="$target" 'BEGIN { exit !(t >= x) }' && return 0
        nap 0.01
      done ;;
    cycle-end=*)
      local n=${when#cycle-end=} c
      while ! stopping; do
        c=$(checkpoint_value "$OUT/checkpoints/estimator.json" cycle)
        [[ "$c" =~ ^[0-9]+$ ]] && (( c > n )) && return 0
        nap 0.002
      done ;;
    *)
      # Wall seconds after sensor-sim's first sample.
      while ! stopping && [[ -z "$(grep -m1 -F "$PUBLISHED_MARK" "$OUT/logs/sensor-sim.log" 2>/dev/null)" ]]; do nap 0.01; done
      stopping && return 1
      sleep "$when"
      return 0 ;;
  esac
  return 1
}

# Watches NAME after the kill of OLD_PID at KILL_NS: its respawn and its first publication again.
observe_recovery() { # fault_index name old_pid kill_ns
  local index=$1 name=$2 old=$3 kill_ns=$4 pid="" stamp="" deadline=$(( $4 + 60000000000 ))
  local why=""
  [[ $RESPAWN -eq 0 ]] && why="not respawned (--no-respawn)"
  local done_already; done_already=$(cat "$OUT/restarts.log" 2>/dev/null | grep -c " $name ")
  (( done_already >= MAX_RESTARTS )) && why="not respawned (--max-restarts $MAX_RESTARTS reached)"
  if [[ -n "$why" ]]; then
    echo "{\"fault\": $index, \"process\": \"$name\", \"recovered\": false, \"why\": \"$why\"}" >> "$OUT/recoveries.jsonl"
    return
  fi
  while ! stopping && (( $(now_ns) < deadline )); do
    pid=$(pid_of "$name")
    [[ -n "$pid" && "$pid" != "$old" ]] && break
    pid=""
    nap 0.005
  done
  if [[ -z "$pid" ]]; then
    echo "{\"fault\": $index, \"process\": \"$name\", \"recovered\": false, \"why\": \"not respawned\"}" >> "$OUT/recoveries.jsonl"
    return
  fi
  local respawn_ns; respawn_ns=$(now_ns)
  while ! stopping && (( $(now_ns) < deadline )); do
    stamp=$(published_stamp "$name" "$pid")
    [[ -n "$stamp" ]] && break
    nap 0.01
  done
  if [[ -z "$stamp" ]]; then
    echo "{\"fault\": $index, \"process\": \"$name\", \"pid\": $pid, \"recovered\": false, \"respawned_after_s\": $(seconds_between "$kill_ns" "$respawn_ns"), \"why\": \"respawned, but published nothing\"}" >> "$OUT/recoveries.jsonl"
    return
  fi
  local published_ns; published_ns=$(date -u -d "$stamp" +%s%N)
  echo "{\"fault\": $index, \"process\": \"$name\", \"pid\": $pid, \"recovered\": true, \"respawned_after_s\": $(seconds_between "$kill_ns" "$respawn_ns"), \"publishing_again_at\": \"$stamp\", \"publishing_again_after_s\": $(seconds_between "$kill_ns" "$published_ns")}" >> "$OUT/recoveries.jsonl"
  say "recovered: $name publishing again $(seconds_between "$kill_ns" "$published_ns") s after the SIGKILL (pid $pid)"
}

# One scheduled fault; INDEX numbers the faults of the run (their order in faults.jsonl may differ).
inject() { # index kind spec
  local index=$1 kind=$2 spec=$3 name when dur=""
  name=${spec%%@*}; when=${spec#*@}
  if [[ $kind == stall ]]; then dur=${when##*:}; when=${when%:*}; fi
  wait_until "$when" || return
  local pid; pid=$(pid_of "$name")
  [[ -z "$pid" ]] && { say "fault $index: $name is not running at $when; nothing injected"; return; }
  # The signal first (a kill at a cycle end must not wait for the bookkeeping); recoveries are timed from at_ns.
  local sig=KILL at_ns
  [[ $kind == stall ]] && sig=STOP
  at_ns=$(( ${EPOCHREALTIME/[.,]/} * 1000 )) # no fork between this stamp and the signal
  kill "-$sig" "$pid" 2>/dev/null || { say "fault $index: $name (pid $pid) was gone already"; return; }
  local stamp; stamp=$(utc_now)
  local sim; sim=$(checkpoint_value "$OUT/checkpoints/sensor-sim.json" next_t_s)
  local where="\"at\": \"$when\", \"sim_t_s\": ${sim:-null}"
  if [[ $kind == kill ]]; then
    say "fault $index: SIGKILL $name (pid $pid) at $when"
    echo "{\"fault\": $index, \"time\": \"$stamp\", \"kind\": \"kill\", \"process\": \"$name\", \"pid\": $pid, $where}" >> "$OUT/faults.jsonl"
    observe_recovery "$index" "$name" "$pid" "$at_ns"
  else
    say "fault $index: SIGSTOP $name (pid $pid) at $when for ${dur}s"
    echo "{\"fault\": $index, \"time\": \"$stamp\", \"kind\": \"stall\", \"process\": \"$name\", \"pid\": $pid, $where, \"duration_s\": $dur}" >> "$OUT/faults.jsonl"
    sleep "$dur"
    kill -CONT "$pid" 2>/dev/null
    say "fault $index: SIGCONT $name (pid $pid)"
    echo "{\"fault\": $index, \"process\": \"$name\", \"pid\": $pid, \"recovered\": true, \"resumed_after_s\": $(seconds_between "$at_ns" "$(now_ns)")}" >> "$OUT/recoveries.jsonl"
  fi
}

# --- the run ---------------------------------------------------------------------------------------------
START_NS=$(now_ns)
say "run directory $OUT, prefix $PREFIX, scenario $SCENARIO"
[[ $PIN -eq 1 ]] && say "pinned: sensor-sim, compensator, recorder on CPU $PATH_CPU; estimator, supervisor on CPUs $OTHER_CPUS"
# Consumers first, so the sensor finds its subscribers; the sensor waits for the three raw subscribers. The
# compensator first of all: iceoryx2 notifies raw's listeners in the order they attached, so it usually wakes
# first. (The recorder subscribes to nav before raw, so it never misses the first nav samples.)
start compensator run $BUSY_POLL
start estimator run $BUSY_POLL
start recorder run $BUSY_POLL
RECORDER_KEEPER=${KEEPERS[-1]}
start supervisor run $BUSY_POLL
start sensor-sim run $BUSY_POLL ${SPEED:+--speed "$SPEED"}

for spec in "${KILLS[@]}"; do inject "$INDEX" kill "$spec" & INJECTORS+=($!); INDEX=$((INDEX + 1)); done
for spec in "${STALLS[@]}"; do inject "$INDEX" stall "$spec" & INJECTORS+=($!); INDEX=$((INDEX + 1)); done

# The run ends when the recorder has everything (it exits by itself) or is gone for good: when its keeper
# is done.
while kill -0 "$RECORDER_KEEPER" 2>/dev/null; do sync_faults; nap 0.1; done
stop_all
sync_faults
"$BIN/selforg-bus" cleanup --prefix "$PREFIX" >/dev/null 2>&1 || true
"$BIN/selforg-bus" release --prefix "$PREFIX" >/dev/null 2>&1 || true  # the prefix's global management file (kept by design)
WALL_S=$(seconds_between "$START_NS" "$(now_ns)")

LEFT=$("$BIN/selforg-bus" entries --prefix "$PREFIX" 2>/dev/null | grep -v global_mgmt | wc -l)
if [[ -f "$OUT/summary.json" ]]; then
  "$BIN/recorder" report --run-dir "$OUT" 2>/dev/null || cat "$OUT/summary.json"
else
  say "no summary.json was written (see $OUT/logs/recorder.log)"
fi
say "done in ${WALL_S}s; run directory $OUT; shared-memory entries left for prefix $PREFIX: $LEFT"
[[ -f "$OUT/summary.json" ]]
