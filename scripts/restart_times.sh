#!/usr/bin/env bash
# Measures, for each of sensor-sim, estimator, compensator and supervisor, the time from SIGKILL to the
# process respawned by launch.sh publishing again, over KILLS kills each (default 20), and writes JSON.
#
#   scripts/restart_times.sh [--kills N] [--out FILE] [--spacing-s S]
#
# One paced pipeline run (a long no-fault scenario at 1200 simulated s per wall s) with kills in rotation
# (sensor-sim, estimator, compensator, supervisor, sensor-sim, …) every --spacing-s wall seconds (default 1.2),
# so each process is killed every 4 × spacing seconds and has run longer than launch.sh's --stable-s (1 s here)
# by then: every respawn uses the first backoff delay, 0.2 s, which the measured times include.
#
# "Publishing again" is the respawned process's first publication, timed by the UTC stamp of the line it logs
# then ("first sample published since start (pid N)"); the kill is timed by launch.sh just before the signal:
#   sensor-sim   its first raw sample (it resumes from its checkpoint)
#   estimator    its last estimate, published again right after the restore (the next new one comes at the
#                next cycle end, a matter of the scenario)
#   supervisor   its last mode command, published again right after the restore
#   compensator  its first nav sample (after it has taken the latest estimate from the history)
# The output also has when launch.sh saw the new pid ("respawned_s"), the respawn delays it used, the machine
# and its load before the run. The run directory stays in target/restart-times/run for inspection.
set -euo pipefail

ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
KILLS=20
OUT_FILE="$ROOT/target/restart_times.json"
SPACING=1.2
while [[ $# -gt 0 ]]; do
  case "$1" in
    --kills) KILLS=$2; shift 2 ;;
    --out) OUT_FILE=$2; shift 2 ;;
    --spacing-s) SPACING=$2; shift 2 ;;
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
(cd "$ROOT" && cargo build --release --quiet --bins -p sensor-sim -p estimator -p compensator -p supervisor -p recorder -p protocol)
echo "restart_times.sh: $TOTAL kills over about ${WALL}s of a paced run (run directory $WORK/run)" >&2
"$ROOT/launch.sh" --no-build --scenario "$WORK/scenario.toml" --out "$WORK/run" --prefix "restart-times-$$" \
  --speed "$SPEED" --max-restarts "$TOTAL" --stable-s 1 "${ARGS[@]}" > "$WORK/launch.out" 2> "$WORK/launch.err" || {
  echo "restart_times.sh: launch.sh failed:" >&2; tail -20 "$WORK/launch.err" >&2; exit 1; }

MACHINE=$(printf '{"cpus": %s, "cpu": "%s", "kernel": "%s"}' "$(nproc)" \
  "$(grep -m1 'model name' /proc/cpuinfo | sed 's/.*: //; s/"/\\"/g')" "$(uname -r)")
awk -v machine="$MACHINE" -v kills="$KILLS" -v spacing="$SPACING" -v load="$LOAD_BEFORE" '
  function field(line, key,   m) {
    if (match(line, "\"" key "\": [^,}]*")) { m = substr(line, RSTART, RLENGTH); sub(/^[^:]*: /, "", m); gsub(/"/, "", m); return m }
    return ""
  }
  function sort(a, n,   i, j, t) { for (i = 2; i <= n; i++) { t = a[i]; for (j = i - 1; j >= 1 && a[j] > t; j--) a[j + 1] = a[j]; a[j + 1] = t } }
  function median(a, n) { return n % 2 ? a[(n + 1) / 2] : (a[n / 2] + a[n / 2 + 1]) / 2 }
  {
    p = field($0, "process")
    if (field($0, "recovered") != "true" || field($0, "publishing_again_after_s") == "") { failed[p]++; next }
    n[p]++; t[p, n[p]] = field($0, "publishing_again_after_s"); r[p, n[p]] = field($0, "respawned_after_s")
  }
  END {
    printf "{\n  \"machine\": %s,\n  \"kills_per_process\": %d,\n  \"spacing_s\": %s,\n  \"respawn_delay_s\": 0.2,\n  \"load_average_1min_before\": %s,\n  \"processes\": {", machine, kills, spacing, load
    split("sensor-sim estimator compensator supervisor", names, " ")
    for (k = 1; k <= 4; k++) {
      p = names[k]; m = n[p] + 0
      for (i = 1; i <= m; i++) { a[i] = t[p, i] + 0; b[i] = r[p, i] + 0 }
      sort(a, m); sort(b, m)
      printf "%s\n    \"%s\": {\"kills\": %d, \"not_recovered\": %d", (k > 1 ? "," : ""), p, m + failed[p], failed[p] + 0
      if (m > 0) printf ", \"publishing_again_s\": {\"median\": %.3f, \"max\": %.3f, \"min\": %.3f}, \"respawned_s\": {\"median\": %.3f, \"max\": %.3f}", median(a, m), a[m], a[1], median(b, m), b[m]
      printf ", \"samples_s\": ["
      for (i = 1; i <= m; i++) printf "%s%.3f", (i > 1 ? ", " : ""), t[p, i]
      printf "]}"
    }
    printf "\n  }\n}\n"
  }' "$WORK/run/recoveries.jsonl" > "$OUT_FILE.tmp"
# The respawn delays launch.sh used (all 0.2 s when every process ran --stable-s between its kills).
DELAYS=$(awk '{ print $5 }' "$WORK/run/restarts.log" | sort | uniq -c | awk '{ printf "%s\"%s\": %s", (NR > 1 ? ", " : ""), $2, $1 }')
sed "s|^  \"respawn_delay_s\": 0.2,|  \"respawn_delays_s\": {$DELAYS},|" "$OUT_FILE.tmp" > "$OUT_FILE" && rm -f "$OUT_FILE.tmp"
cat "$OUT_FILE"
echo "restart_times.sh: written to $OUT_FILE" >&2
