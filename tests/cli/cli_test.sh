#!/usr/bin/env bash
# End-to-end checks of the kerb command line: the main job's command runs and prints its metrics,
# and bad input gives exit code 2 with a message naming the file or key and the reason.
# Usage: cli_test.sh PATH/TO/kerb
set -uo pipefail
kerb="$1"
failures=0

# expect EXIT_CODE PATTERN -- ARGS...: runs kerb ARGS, checks the exit code and that the combined
# output matches the extended regular expression PATTERN.
expect() {
  local code="$1" pattern="$2"
  shift 3
  local out rc
  out=$("$kerb" "$@" 2>&1)
  rc=$?
  if [ "$rc" != "$code" ] || ! grep -Eq -- "$pattern" <<<"$out"; then
    echo "FAIL: kerb $* (exit $rc, expected $code; output should match: $pattern)"
    echo "$out" | sed 's/^/    /'
    failures=$((failures + 1))
  else
    echo "ok: kerb $*"
  fi
}

expect 0 "mean return" -- eval --controller baseline --episodes 2
expect 0 "mean \|d\|" -- eval --controller baseline --episodes 2
expect 0 "lane departures +0" -- eval --task lane_keeping --episodes 2
expect 0 "60 km/h" -- eval --episodes 1 --set env.speed_kmh=60
expect 2 "unknown configuration key: --set env.sped_kmh" -- eval --episodes 1 --set env.sped_kmh=60
expect 2 "--set env.speed_kmh: 500 is out of range" -- eval --episodes 1 --set env.speed_kmh=500
expect 2 "config file '/nonexistent.toml': cannot open" -- eval --config /nonexistent.toml
expect 2 "road file '/nonexistent/road.csv': cannot open" -- eval --set env.road=/nonexistent/road.csv
expect 2 "either --config or --task" -- eval --task lane_keeping --config /x.toml

if [ "$failures" -gt 0 ]; then
  echo "$failures CLI check(s) failed"
  exit 1
fi
echo "all CLI checks passed"
