#!/usr/bin/env bash
# Measures, for each of sensor-sim, estimator, compensator and supervisor, the time from SIGKILL to the
# process respawned by launch.sh publishing again, over KILLS kills each (default 20), and writes JSON.
#
#   scripts/restart_times.sh [--kills N] [--out FILE] [--spacing-s S] [--no-build]
#
# One paced pipeline run (a long no-fault scenario at 1200 simulated s per wall s) with kills in rotation
# (sensor-sim, estimator, compensator, supervisor, sensor-sim, …) every --spacing-s wall seconds (default 1.2),
# so each process is killed every 4 × spacing seconds and has run longer than the launcher's --stable-s (1 s
# here) by then: every respawn is a first failure, which the restart policy restarts at once (delay 0).
#
# "Publishing again" is the respawned process's first publication, the CLOCK_MONOTONIC stamp in the status
# file it writes then (DIR/status/NAME.json, runtime::status); the kill is stamped by the launcher just before
# the signal (faults.json → recoveries → publishing_again_after_s):
#   sensor-sim   its first raw sample (it resumes from its checkpoint)
#   estimator    its last estimate, published again right after the restore (the next new one comes at the
#                next cycle end, a matter of the scenario)
#   supervisor   its last mode command, published again right after the restore
#   compensator  its first nav sample (after it has taken the latest estimate from the history)
# The output also has when the launcher had started the new instance ("respawned_s"), the respawn delays it
# used, the machine and its load before the run. The run directory stays in target/restart-times/run. Needs jq.
set -euo pipefail

ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
KILLS=20
OUT_FILE="$ROOT/target/restart_times.json"
SPACING=1.2
BUILD=1
while [[ $# -gt 0 ]]; do
  case "$1" in
    --kills) KILLS=$2; shift 2 ;;
    --out) OUT_FILE=$2; shift 2 ;;
    --spacing-s) SPACING=$2; shift 2 ;;
    --no-build) BUILD=0; shift ;;
    -h|--help) sed -n '2,20p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "restart_times.sh: unknown option '$1'" >&2; exit 2 ;;
  esac
done

PROCS=(sensor-sim estimator compensator supervisor)
SPEED=1200
TOTAL=$(( KILLS * ${#PROCS[@]} ))
# Long enough for every kill plus 20 s of margin (wall seconds × speed = simulated seconds; 600 s cycles).
WALL=$(awk -v n="$TOTAL" -v s="$SPACING" 'BEGIN { printf "%d", 3 + n * s + 20 }')
DURATION=$(( (WALL * SPEED / 600 + 1) * 600 ))

# The run directory stays for inspection (logs, faults.json, restarts.json); the next measurement clears it.
WORK="$ROOT/target/restart-times"
rm -rf "$WORK" && mkdir -p "$WORK"
sed -e "s/^duration_s = .*/duration_s = $DURATION/" "$ROOT/scenarios/no_fault.toml" > "$WORK/scenario.toml"
ARGS=()
for ((k = 0; k < TOTAL; k++)); do
  ARGS+=(--kill "${PROCS[k % ${#PROCS[@]}]}@$(awk -v k="$k" -v s="$SPACING" 'BEGIN { printf "%.2f", 2 + k * s }')")
done

LOAD_BEFORE=$(cut -d' ' -f1 /proc/loadavg)
[[ $BUILD -eq 0 ]] || (cd "$ROOT" && cargo build --release --quiet --bins)
echo "restart_times.sh: $TOTAL kills over about ${WALL}s of a paced run (run directory $WORK/run)" >&2
"$ROOT/launch.sh" --no-build --scenario "$WORK/scenario.toml" --out "$WORK/run" --prefix "restart-times-$$" \
  --speed "$SPEED" --max-restarts "$TOTAL" --stable-s 1 --progress never "${ARGS[@]}" > "$WORK/launch.out" 2> "$WORK/launch.err" || {
  echo "restart_times.sh: launch.sh failed:" >&2; tail -20 "$WORK/launch.err" >&2; exit 1; }

jq -n --slurpfile f "$WORK/run/faults.json" --slurpfile r "$WORK/run/restarts.json" \
  --arg cpu "$(grep -m1 'model name' /proc/cpuinfo | sed 's/.*: //')" --arg kernel "$(uname -r)" \
  --argjson cpus "$(nproc)" --argjson kills "$KILLS" --argjson spacing "$SPACING" --argjson load "$LOAD_BEFORE" '
  def median: sort | if length == 0 then null elif length % 2 == 1 then .[length / 2 | floor] else (.[length / 2 - 1] + .[length / 2]) / 2 end;
  ($f[0].recoveries) as $rec |
  {machine: {cpus: $cpus, cpu: $cpu, kernel: $kernel}, kills_per_process: $kills, spacing_s: $spacing,
   respawn_delays_s: ($r[0] | group_by(.delay_s) | map({key: (.[0].delay_s | tostring), value: length}) | from_entries),
   load_average_1min_before: $load,
   processes: (["sensor-sim", "estimator", "compensator", "supervisor"] | map(. as $p |
     ($rec | map(select(.process == $p))) as $all | ($all | map(select(.recovered))) as $ok |
     {key: $p, value: {kills: ($all | length), not_recovered: (($all | length) - ($ok | length)),
       publishing_again_s: {median: ($ok | map(.publishing_again_after_s) | median), max: ($ok | map(.publishing_again_after_s) | max), min: ($ok | map(.publishing_again_after_s) | min)},
       respawned_s: {median: ($ok | map(.respawned_after_s) | median), max: ($ok | map(.respawned_after_s) | max)},
       samples_s: ($ok | map(.publishing_again_after_s))}}) | from_entries)}' > "$OUT_FILE"
cat "$OUT_FILE"
echo "restart_times.sh: written to $OUT_FILE" >&2
