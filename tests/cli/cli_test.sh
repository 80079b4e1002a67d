#!/usr/bin/env bash
# End-to-end checks of the kerb command line: the main job's command runs and prints its metrics,
# and bad input gives exit code 2 with a message naming the file or key and the reason.
# Usage: cli_test.sh PATH/TO/kerb
set -uo pipefail
kerb="$(realpath -- "$1")"  # absolute: some checks run from another folder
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

# kerb train writes a run folder that kerb eval --checkpoint reads, and never overwrites a run.
run=$(mktemp -d)
trap 'rm -rf "$run"' EXIT
expect 0 "kerb train: done" -- train --task lane_keeping --algo ppo --seed 3 --epochs 2 --out "$run/r" --threads 2 \
  --set train.iterations_per_epoch=2 --set train.checkpoint_every=1
for f in config.toml run.toml progress.csv checkpoints/final.kerbckpt checkpoints/epoch_0002.kerbckpt; do
  if [ ! -s "$run/r/$f" ]; then echo "FAIL: kerb train did not write $f"; failures=$((failures + 1)); fi
done
if [ "$(wc -l < "$run/r/progress.csv")" != 3 ]; then
  echo "FAIL: progress.csv should hold a header and 2 epochs"; failures=$((failures + 1))
fi
expect 2 "already holds a run" -- train --task lane_keeping --epochs 1 --out "$run/r"
# --force replaces the run: the old run's epoch checkpoints and a partial checkpoint write go, other files stay.
cp -r "$run/r" "$run/rf" && touch "$run/rf/checkpoints/final.kerbckpt.tmp.12345" "$run/rf/checkpoints/notes.txt"
expect 0 "kerb train: done" -- train --task lane_keeping --algo ppo --epochs 1 --out "$run/rf" --force \
  --set train.iterations_per_epoch=1 --set train.checkpoint_every=1
if [ "$(cd "$run/rf/checkpoints" && ls | tr '\n' ' ')" != "epoch_0001.kerbckpt final.kerbckpt notes.txt " ]; then
  echo "FAIL: train --force left the old run's checkpoints: $(ls "$run/rf/checkpoints" | tr '\n' ' ')"
  failures=$((failures + 1))
fi
expect 0 "mean \|d\|" -- eval --checkpoint "$run/r/checkpoints/final.kerbckpt" --episodes 2
# Without averaging the final checkpoint is the last epoch's; with train.policy_average_fraction it holds the
# mean of the last epochs' policies (the trainer's tests check the mean), the epoch checkpoints the learners'.
if ! cmp -s "$run/r/checkpoints/final.kerbckpt" "$run/r/checkpoints/epoch_0002.kerbckpt"; then
  echo "FAIL: without averaging final.kerbckpt should equal epoch_0002.kerbckpt"; failures=$((failures + 1))
fi
expect 0 "kerb train: done" -- train --task lane_keeping --algo ppo --seed 3 --epochs 2 --out "$run/avg" --threads 2 \
  --set train.iterations_per_epoch=2 --set train.checkpoint_every=1 --set train.policy_average_fraction=1
# (The epoch checkpoints' policies are the plain run's; their training states, which hold the running mean,
# are not: compared by what the policies do.)
policy_of() { "$kerb" eval --checkpoint "$1" --episodes 3 2>&1 | tail -n +2; }
if [ "$(policy_of "$run/r/checkpoints/epoch_0002.kerbckpt")" != "$(policy_of "$run/avg/checkpoints/epoch_0002.kerbckpt")" ] ||
   cmp -s "$run/avg/checkpoints/final.kerbckpt" "$run/avg/checkpoints/epoch_0002.kerbckpt"; then
  echo "FAIL: with averaging the epoch checkpoints should be the plain run's and final.kerbckpt differ"
  failures=$((failures + 1))
fi
# scripts/average_checkpoints.py averages epoch checkpoints as the trainer does: the mean of the run's two
# epoch policies evaluates as its final checkpoint.
script_avg=$(/usr/bin/python3 "$(dirname "$0")/../../scripts/average_checkpoints.py" --last 2 --run "$run/avg" 2>&1)
if [ "$("$kerb" eval --checkpoint "$run/avg/checkpoints/average_last_2.kerbckpt" --episodes 2 | grep -v checkpoint)" != \
     "$("$kerb" eval --checkpoint "$run/avg/checkpoints/final.kerbckpt" --episodes 2 | grep -v checkpoint)" ]; then
  echo "FAIL: average_checkpoints.py's mean does not evaluate as the trainer's ($script_avg)"; failures=$((failures + 1))
fi
expect 2 "train.policy_average_fraction: 1.5 is out of range" -- train --task lane_keeping --epochs 2 \
  --out "$run/avg_bad" --set train.policy_average_fraction=1.5
expect 2 "unknown configuration key: --set train.epoch" -- train --epochs 1 --out "$run/s" --set train.epoch=3
expect 2 "cannot open" -- eval --checkpoint "$run/none.kerbckpt"

# Arguments that used to be taken silently for something else.
expect 2 "'-5' is not a seed" -- train --epochs 1 --out "$run/bad_seed" --seed -5
expect 2 "'9223372036854775808' is not a seed" -- train --epochs 1 --out "$run/bad_seed" --seed 9223372036854775808
expect 2 "'-1' is not a seed" -- eval --episodes 1 --seed -1
expect 2 "'1x' is not a seed" -- render --out "$run/bad.mp4" --seed 1x
expect 2 "epochs.*-5" -- train --epochs -5 --out "$run/bad_epochs"
expect 2 "must not be empty" -- train --epochs 1 --out ''
expect 2 "must not be empty" -- compare --epochs 1 --out ''
if [ -e "$run/bad_seed" ] || [ -e "$run/bad_epochs" ]; then
  echo "FAIL: a refused train left a folder"; failures=$((failures + 1))
fi
# A configuration too big for memory names the keys that size it, and leaves no run folder. (Not under
# AddressSanitizer, whose shadow memory needs more address space than the limit leaves.)
if ! ldd "$kerb" | grep libasan > /dev/null; then  # not grep -q: under pipefail, ldd's SIGPIPE would count
  out=$(ulimit -v 8000000; "$kerb" train --epochs 1 --out "$run/huge" --set train.learners=256 \
    --set train.steps_per_iteration=1000000 2>&1)
  rc=$?
  if [ "$rc" != 2 ] || ! grep -q "train.learners = 256 x train.steps_per_iteration" <<<"$out" || [ -e "$run/huge" ]; then
    echo "FAIL: a run too big for memory (exit $rc): $out"; failures=$((failures + 1))
  else
    echo "ok: a run too big for memory names its keys"
  fi
fi
# One process per folder: a second train into a running run's folder is refused; the lock of a
# killed process is not (the kernel drops it); a killed comparison takes its runs with it.
wait_for() {  # wait_for FILE: up to 30 s until FILE exists
  for _ in $(seq 300); do [ -e "$1" ] && return 0; sleep 0.1; done
  return 1
}
"$kerb" train --epochs 1000 --out "$run/locked" > /dev/null 2>&1 &
holder=$!
wait_for "$run/locked/progress.csv"
expect 2 "is in use by another kerb process \(pid $holder, kerb train" -- train --epochs 1 --out "$run/locked" --force
kill -9 "$holder"; wait "$holder" 2> /dev/null
expect 0 "kerb train: done" -- train --epochs 1 --out "$run/locked" --force --set train.iterations_per_epoch=1
"$kerb" compare --algos ppo --seeds 1 --epochs 1000 --out "$run/killed" --no-video --no-plots > /dev/null 2>&1 &
holder=$!
wait_for "$run/killed/runs/ppo_seed1/progress.csv"
expect 2 "is in use by another kerb process \(pid $holder, kerb compare" -- compare --algos ppo --seeds 1 \
  --epochs 1000 --out "$run/killed" --resume
kill -9 "$holder"; wait "$holder" 2> /dev/null
for _ in $(seq 50); do pgrep -f -- "--out $run/killed/runs" > /dev/null || break; sleep 0.1; done
if pgrep -f -- "--out $run/killed/runs" > /dev/null; then
  echo "FAIL: a killed kerb compare left its kerb train running"; failures=$((failures + 1))
  pkill -9 -f -- "--out $run/killed/runs"
else
  echo "ok: a killed kerb compare takes its runs with it"
fi
# Clean interruption: SIGINT stops kerb train at an iteration boundary with its policy kept and the
# run marked incomplete (exit 130); SIGTERM to kerb compare goes on to its runs (exit 143). Job
# control on, so that a background job does not start with SIGINT ignored.
set -m
"$kerb" train --epochs 1000 --out "$run/int" > "$run/int.log" 2>&1 &
holder=$!
set +m
wait_for "$run/int/checkpoints" && for _ in $(seq 300); do [ "$(wc -l < "$run/int/progress.csv")" -ge 2 ] && break; sleep 0.1; done
kill -INT "$holder"; wait "$holder"; rc=$?
if [ "$rc" != 130 ] || ! grep -q "interrupted by SIGINT" "$run/int.log" || ! grep -q "interrupted by SIGINT" "$run/int/INCOMPLETE" ||
   [ -e "$run/int/checkpoints/final.kerbckpt" ]; then
  echo "FAIL: kerb train on SIGINT (exit $rc): $(tail -2 "$run/int.log")"; failures=$((failures + 1))
else
  echo "ok: kerb train stops cleanly on SIGINT"
fi
expect 0 "mean return" -- eval --checkpoint "$run/int/checkpoints/interrupted.kerbckpt" --episodes 1
expect 0 "kerb train: done" -- train --epochs 1 --out "$run/int" --force --set train.iterations_per_epoch=1
if [ -e "$run/int/INCOMPLETE" ] || [ -e "$run/int/checkpoints/interrupted.kerbckpt" ]; then
  echo "FAIL: train --force kept the interrupted run's marker or checkpoint"; failures=$((failures + 1))
fi
set -m
"$kerb" compare --algos ppo --seeds 2 --jobs 2 --epochs 1000 --out "$run/cint" --no-video --no-plots > "$run/cint.log" 2>&1 &
holder=$!
set +m
wait_for "$run/cint/runs/ppo_seed1/progress.csv" && wait_for "$run/cint/runs/ppo_seed2/progress.csv"
kill -TERM "$holder"; wait "$holder"; rc=$?
if [ "$rc" != 143 ] || ! grep -q "interrupted by SIGTERM" "$run/cint.log" ||
   [ "$(cat "$run"/cint/runs/*/INCOMPLETE 2> /dev/null | grep -c "interrupted by SIGTERM")" != 2 ]; then
  echo "FAIL: kerb compare on SIGTERM (exit $rc): $(cat "$run/cint.log")"; failures=$((failures + 1))
else
  echo "ok: kerb compare passes SIGTERM on to its runs and waits for them"
fi
# A preset written from scratch is told which of kerb's defaults differ from the shipped preset of its
# task; a shipped preset is not; config.toml carries each key's doc line.
printf 'task = "lane_keeping"\n' > "$run/scratch.toml"
expect 0 "note: 5 keys absent from .*scratch.toml.*cpo.damping = 0.1 \(the preset: 1.0\)" -- \
  train --config "$run/scratch.toml" --algo pcpo --epochs 1 --out "$run/scratch_run" --set train.iterations_per_epoch=1
if "$kerb" train --task lane_keeping --algo pcpo --epochs 1 --out "$run/shipped_run" --set train.iterations_per_epoch=1 2>&1 |
    grep -q "note:"; then
  echo "FAIL: kerb train on a shipped preset printed a note about defaults"; failures=$((failures + 1))
else
  echo "ok: kerb train on a shipped preset prints no note about defaults"
fi
if grep -Eq '^cpo.damping = 1.0 +# added to the Fisher matrix' "$run/shipped_run/config.toml"; then
  echo "ok: config.toml carries each key's doc line"
else
  echo "FAIL: config.toml should carry cpo.damping's doc line"; sed 's/^/    /' "$run/shipped_run/config.toml" | head; failures=$((failures + 1))
fi

# kerb eval --checkpoint inside the checkpoints folder still finds the run's config.toml.
expect 0 "kerb train: done" -- train --task lane_keeping --algo ppo --epochs 1 --out "$run/r60" \
  --set train.iterations_per_epoch=1 --set env.speed_kmh=60
from_run=$("$kerb" eval --checkpoint "$run/r60/checkpoints/final.kerbckpt" --episodes 3 2>&1 | tail -n +2)
from_inside=$(cd "$run/r60/checkpoints" && "$kerb" eval --checkpoint final.kerbckpt --episodes 3 2>&1 | tail -n +2)
from_preset=$("$kerb" eval --checkpoint "$run/r60/checkpoints/final.kerbckpt" --task lane_keeping --episodes 3 2>&1 | tail -n +2)
if [ "$from_inside" != "$from_run" ] || [ "$from_inside" == "$from_preset" ]; then
  echo "FAIL: kerb eval --checkpoint final.kerbckpt inside the checkpoints folder did not read the run's config.toml"
  failures=$((failures + 1))
else
  echo "ok: kerb eval --checkpoint final.kerbckpt inside the checkpoints folder reads the run's config.toml"
fi

# CPO and Parallel CPO train through the same command and log one row per iteration.
for algo in cpo pcpo; do
  expect 0 "kerb train: $algo on lane_keeping" -- train --task lane_keeping --algo $algo --seed 2 --epochs 1 \
    --out "$run/$algo" --set train.iterations_per_epoch=3
  if [ "$(wc -l < "$run/$algo/iterations.csv")" != 4 ]; then
    echo "FAIL: $algo: iterations.csv should hold a header and 3 iterations"; failures=$((failures + 1))
  fi
  if ! head -1 "$run/$algo/iterations.csv" | grep -q "feasible_learners,c,q,r,s,case,lambda,nu"; then
    echo "FAIL: $algo: iterations.csv lacks CPO's columns"; failures=$((failures + 1))
  fi
  expect 0 "mean \|d\|" -- eval --checkpoint "$run/$algo/checkpoints/final.kerbckpt" --episodes 1
done
# Two constraints (lane_keeping_validity): one risk critic and one set of columns per constraint, in
# the logs and the checkpoint; a further risk needs its limit, and a limit needs its risk.
for algo in pcpo ppo-lag; do
  expect 0 "kerb train: $algo on lane_keeping" -- train --task lane_keeping_validity --algo $algo --seed 2 --epochs 1 \
    --out "$run/v_$algo" --set train.iterations_per_epoch=3
  if ! head -1 "$run/v_$algo/progress.csv" | grep "risk_estimate_lateral_acceleration,eval_risk_estimate_lateral_acceleration" > /dev/null; then
    echo "FAIL: $algo: progress.csv lacks the second constraint's columns"; failures=$((failures + 1))
  fi
  expect 0 "mean \|d\|" -- eval --checkpoint "$run/v_$algo/checkpoints/final.kerbckpt" --episodes 1
done
if ! head -1 "$run/v_pcpo/iterations.csv" | grep "c_lateral_acceleration,r_lateral_acceleration,s_lateral_acceleration" > /dev/null; then
  echo "FAIL: pcpo's iterations.csv lacks the second constraint's c, r, s"; failures=$((failures + 1))
fi
if ! head -1 "$run/v_ppo-lag/iterations.csv" | grep "lagrange_multiplier_lateral_acceleration" > /dev/null; then
  echo "FAIL: ppo-lag's iterations.csv lacks the second multiplier"; failures=$((failures + 1))
fi
if ! grep -a "risk_lateral_acceleration" "$run/v_pcpo/checkpoints/final.kerbckpt" > /dev/null; then
  echo "FAIL: the checkpoint lacks the second constraint's risk critic"; failures=$((failures + 1))
fi
expect 2 "train.risk_limit_lateral_acceleration: missing" -- train --task lane_keeping --epochs 1 --out "$run/v_bad" \
  --set env.validity_risk=1
expect 2 "train.risk_limit_yaw: the task has no further risk" -- train --task lane_keeping --epochs 1 \
  --out "$run/v_bad" --set train.risk_limit_yaw=1
# Golden regression: a short seeded run's final checkpoint hashes as recorded for this build's flags
# (tests/cli/golden.tsv; flags without a recorded hash are reported, not compared).
expect 0 "kerb train: done" -- train --task lane_keeping --algo pcpo --seed 5 --epochs 3 --threads 2 \
  --set train.iterations_per_epoch=5 --out "$run/golden"
flags=$(sed -n 's/^cxx_flags = "\(.*\)"$/\1/p' "$run/golden/run.toml")
want=$(grep -v '^#' "$(dirname "$0")/golden.tsv" | awk -F'\t' -v f="$flags" '$1 == f {print $2}')
got=$(sha256sum "$run/golden/checkpoints/final.kerbckpt" | cut -d' ' -f1)
if [ -z "$want" ]; then
  echo "ok: golden regression not compared: no recorded hash for the flags '$flags'"
elif [ "$got" != "$want" ]; then
  echo "FAIL: golden regression: the final checkpoint hashes $got, recorded $want (flags '$flags')"
  failures=$((failures + 1))
else
  echo "ok: golden regression: the final checkpoint hashes as recorded"
fi
# The intersection task: its baseline, training and a checkpoint's evaluation through the same verbs.
expect 0 "collisions" -- eval --task intersection --episodes 5
expect 0 "mean optimal return" -- eval --task intersection --controller optimum --episodes 5
expect 2 "lane keeping has only the baseline" -- eval --controller optimum --episodes 1
expect 0 "kerb train: pcpo on intersection" -- train --task intersection --algo pcpo --seed 2 --epochs 1 \
  --out "$run/ix" --set train.iterations_per_epoch=2
if ! head -1 "$run/ix/progress.csv" | grep -q "successes"; then
  echo "FAIL: intersection progress.csv lacks the successes column"; failures=$((failures + 1))
fi
expect 0 "successes" -- eval --checkpoint "$run/ix/checkpoints/final.kerbckpt" --episodes 3
expect 2 "env.speed_min_mps" -- eval --task intersection --set env.speed_min_mps=-1
# The paper's preset by name, per-episode rows, decisions every 5 steps.
expect 0 "collisions" -- eval --task intersection_paper --episodes 4 --episodes-csv "$run/eps.csv"
if [ "$(wc -l < "$run/eps.csv")" != 5 ] || ! head -1 "$run/eps.csv" | grep -q "collided_a"; then
  echo "FAIL: --episodes-csv should hold a header and 4 episodes"; failures=$((failures + 1))
fi
expect 2 "only the intersection" -- eval --episodes 1 --episodes-csv "$run/lk.csv"
expect 0 "decisions +every 5 steps" -- eval --task intersection --episodes 2 --set env.action_repeat=5
expect 2 "env.action_repeat" -- eval --task intersection --set env.action_repeat=0
expect 2 "pcpo.rule" -- train --algo pcpo --epochs 1 --out "$run/bad3" --set pcpo.rule=feasible
# Behaviour cloning, and training that starts from its policy.
expect 0 "kerb clone: done" -- clone --task intersection --out "$run/clone" --rounds 1 --episodes 5 \
  --fit-epochs 2 --eval-episodes 5
expect 2 "already holds a cloned policy" -- clone --task intersection --out "$run/clone" --rounds 0
expect 0 "successes" -- eval --checkpoint "$run/clone/checkpoints/final.kerbckpt" --episodes 3
expect 0 "kerb train: done" -- train --task intersection --algo ppo --epochs 1 --out "$run/fromclone" \
  --set train.iterations_per_epoch=2 --init-policy "$run/clone/checkpoints/final.kerbckpt"
expect 2 "init-policy.*differ" -- train --task lane_keeping --algo ppo --epochs 1 --out "$run/badinit" \
  --init-policy "$run/clone/checkpoints/final.kerbckpt"
expect 2 "cpo.max_kl" -- train --algo cpo --epochs 1 --out "$run/bad" --set cpo.max_kl=-1
expect 2 "algo" -- train --algo sac --epochs 1 --out "$run/bad2"
# The Lagrangian baselines: the multiplier is a column of iterations.csv; their settings are checked.
expect 0 "kerb train: done" -- train --algo pid-lag --epochs 1 --out "$run/pidlag" --set train.iterations_per_epoch=2
if ! head -1 "$run/pidlag/iterations.csv" | grep "lagrange_multiplier,j_risk,pid_p,pid_i,pid_d" > /dev/null; then
  echo "FAIL: pid-lag's iterations.csv has no multiplier columns"; failures=$((failures + 1))
fi
expect 2 "pid.p_smoothing" -- train --algo pid-lag --epochs 1 --out "$run/bad3" --set pid.p_smoothing=1
expect 2 "lagrangian.initial" -- train --algo ppo-lag --epochs 1 --out "$run/bad4" --set lagrangian.initial=200

# The Bullet world behind the same verbs, and kerb validate's fidelity and transfer studies.
expect 0 "lane departures +0" -- eval --episodes 2 --set env.dynamics=bullet
expect 0 "lane departures" -- eval --episodes 1 --set env.dynamics=bullet --set env.bullet_tyres=stock
expect 0 "mean \|d\|" -- eval --checkpoint "$run/pcpo/checkpoints/final.kerbckpt" --episodes 1 --set env.dynamics=bullet
expect 2 "vehicle.friction_coefficient" -- eval --episodes 1 --set vehicle.friction_coefficient=0.8
expect 2 "env.physics_hz" -- eval --episodes 1 --set env.dynamics=bullet --set env.physics_hz=75
expect 0 "policy on bullet_slip: return" -- validate --out "$run/val" --speeds 50 --fit \
  --checkpoint "$run/pcpo/checkpoints/final.kerbckpt" --episodes 2
for f in summary.md metrics.md steady.csv frequency.csv metrics.csv fit.csv transfer.csv \
  timeseries/double_lane_change_50kmh.csv timeseries/step_steer_0.2g_50kmh.csv \
  steady_state_gain.png understeer.png frequency_response.png step_steer.png double_lane_change.png; do
  if [ ! -s "$run/val/$f" ]; then echo "FAIL: kerb validate did not write $f"; failures=$((failures + 1)); fi
done
if ! grep -q "## Where the bicycle model holds" "$run/val/summary.md" || ! grep -q "## Transfer" "$run/val/summary.md"; then
  echo "FAIL: kerb validate's summary.md lacks its sections"; failures=$((failures + 1))
fi
expect 2 "holds a validation already" -- validate --out "$run/val" --speeds 50 --no-plots
expect 0 "wrote" -- validate --out "$run/val" --speeds 50 --no-plots --force
# kerb validate offers the lane-keeping presets only, and refuses an intersection configuration.
expect 2 "--task: intersection not in \{lane_keeping,lane_keeping_validity\}" -- validate --task intersection \
  --out "$run/val2"
expect 2 "needs lane_keeping" -- validate --config "$(dirname "$0")/../../assets/presets/intersection.toml" \
  --out "$run/val2"
expect 2 "speeds" -- validate --out "$run/val3" --speeds 1
KERB_SCRIPTS=/nonexistent expect 1 "plots were not drawn" -- validate --out "$run/val4" --speeds 50 \
  --set env.physics_hz=240

# Headless rendering: an episode video and still of a checkpoint and of the baseline, and training
# videos of all learners.
mkdir -p "$run/v"
# The HUD names a run's checkpoint by its algorithm and seed (and epoch), not by the file's name.
expect 0 "kerb render: lane_keeping \| PCPO seed [0-9]+ \|" -- render --checkpoint "$run/pcpo/checkpoints/final.kerbckpt" \
  --out "$run/v/pcpo.mp4" --still "$run/v/pcpo.png" --width 320 --height 240 --set env.max_episode_steps=40
expect 0 "kerb render: intersection \| baseline" -- render --task intersection --camera overview --out "$run/v/ix.mp4" \
  --width 320 --height 240
expect 0 "video .*videos/epoch_0001.mp4" -- train --task lane_keeping --algo ppo --seed 3 --epochs 1 --out "$run/tv" \
  --set train.iterations_per_epoch=1 --set env.max_episode_steps=20 --video-every 1
for f in v/pcpo.mp4 v/pcpo.png v/ix.mp4 tv/videos/epoch_0001.mp4; do
  if [ ! -s "$run/$f" ]; then echo "FAIL: kerb render/train did not write $f"; failures=$((failures + 1)); fi
done
expect 2 "the folder '/nonexistent/dir' does not exist" -- render --out /nonexistent/dir/x.mp4 --width 64 --height 64 \
  --set env.max_episode_steps=2
expect 2 "must end in .mp4 or .avi" -- render --out "$run/v/x.gif"
expect 2 "camera" -- render --out "$run/v/x.mp4" --camera drone
# A render that fails (here its still) leaves no video, whole or partial.
mkdir -p "$run/failed"
expect 2 "cannot write the PNG" -- render --out "$run/failed/x.mp4" --still "$run/failed/nodir/x.png" \
  --width 64 --height 64 --set env.max_episode_steps=90
if [ -n "$(ls -A "$run/failed")" ]; then
  echo "FAIL: a failed render left $(ls "$run/failed")"; failures=$((failures + 1))
fi

# The renderers are a module that only the commands that draw load: the executable links no rendering
# library, and a kerb without its module trains and evaluates, and names the module when asked to draw.
if ldd "$kerb" | grep -Eq "opencv|OSMesa|avcodec|LLVM"; then
  echo "FAIL: the kerb executable links the rendering stack:"; ldd "$kerb" | grep -E "opencv|OSMesa|avcodec|LLVM"
  failures=$((failures + 1))
fi
mkdir -p "$run/lone"
cp "$kerb" "$run/lone/kerb"
assets="$(cd "$(dirname "$0")/../../assets" && pwd)"
kerb_full=$kerb
kerb="$run/lone/kerb"
KERB_ASSETS=$assets expect 0 "kerb train: done" -- train --task lane_keeping --algo ppo --epochs 1 --out "$run/lone/r" \
  --set train.iterations_per_epoch=1
KERB_ASSETS=$assets expect 2 "lone/kerb-render.so: no such file" -- \
  render --task lane_keeping --out "$run/lone/x.mp4"
KERB_ASSETS=$assets expect 2 "cannot load kerb's renderer" -- train --task lane_keeping --epochs 1 --out "$run/lone/v" \
  --video-every 1
if [ -e "$run/lone/v/progress.csv" ]; then
  echo "FAIL: kerb train trained a run whose videos it cannot draw"; failures=$((failures + 1))
fi
kerb=$kerb_full

# kerb inspect reads a policy's mean and std at given observations, and names a wrong size.
expect 0 "observation 0.3,0 +\| mean [-+][0-9.]+ std [0-9.]+" -- inspect --checkpoint "$run/r/checkpoints/final.kerbckpt" \
  --observation 0,0 --observation 0.3,0
expect 2 "1 values, the policy of .* takes 2" -- inspect --checkpoint "$run/r/checkpoints/final.kerbckpt" --observation 1
expect 2 "'x' is not a number" -- inspect --checkpoint "$run/r/checkpoints/final.kerbckpt" --observation 0,x

# kerb compare: every (algorithm, seed) run as kerb train writes it, the curves over seeds, every final
# policy's evaluation, the summaries, the figures and the first algorithm's video; it resumes and never
# retrains silently.
cmp=(--seeds 2 --epochs 2 --set train.iterations_per_epoch=2 --set env.max_episode_steps=20)
out=$("$kerb" compare --algos pcpo,ppo --out "$run/cmp" "${cmp[@]}" 2>&1); rc=$?
if [ "$rc" != 0 ] || ! grep -Eq "figures in .*cmp/figures/, summary in .*cmp/summary.md, report in .*cmp/report.html" <<<"$out"; then
  echo "FAIL: kerb compare --algos pcpo,ppo --out $run/cmp ${cmp[*]} (exit $rc)"; echo "$out" | sed 's/^/    /'
  failures=$((failures + 1))
fi
# Its line per finished run: how many are done, the time so far and, with a finished run to go by,
# an estimate of the rest; kerb train's epoch lines: the time so far and the estimate.
if ! grep -Eq '^  \[1/4\] .* \| 1 of 4 done, [0-9]+ s elapsed, about [0-9]+ (s|min) left$' <<<"$out" \
  || ! grep -Eq '^  \[4/4\] .* \| 4 of 4 done, [0-9]+ s elapsed$' <<<"$out" \
  || ! grep -Eq '^epoch +1/2 \|.* steps/s \| [0-9]+ s elapsed, about [0-9]+ (s|min) left$' "$run/cmp/runs/ppo_seed1/train.log" \
  || ! grep -Eq '^epoch +2/2 \|.* steps/s \| [0-9]+ s elapsed$' "$run/cmp/runs/ppo_seed1/train.log"; then
  echo "FAIL: kerb compare's lines per run or kerb train's epoch lines lack the elapsed time and the estimate:"
  { grep -E '^  \[' <<<"$out"; grep '^epoch' "$run/cmp/runs/ppo_seed1/train.log"; } | sed 's/^/    /'
  failures=$((failures + 1))
else
  echo "ok: kerb compare's lines per run and kerb train's epoch lines say the time elapsed and left"
fi
for f in curves.csv summary.md summary.json report.html final_eval.csv pcpo_seed1.mp4 pcpo_seed1.png figures/compare.png \
  figures/deviation.png figures/risk.png figures/return.png figures/violations.png runs/pcpo_seed2/progress.csv \
  runs/ppo_seed1/checkpoints/final.kerbckpt runs/ppo_seed2/train.log; do
  if [ ! -s "$run/cmp/$f" ]; then echo "FAIL: kerb compare did not write $f"; failures=$((failures + 1)); fi
done
if [ "$(grep -c '^ppo,' "$run/cmp/curves.csv")" != 2 ] || ! grep -q '"converged_at"' "$run/cmp/summary.json"; then
  echo "FAIL: kerb compare's curves.csv or summary.json is incomplete"; failures=$((failures + 1))
fi
# The final evaluation: one row per run, on 1000 episodes from seed 1, the numbers of kerb eval.
if [ "$(head -1 "$run/cmp/final_eval.csv")" != "algorithm,seed,episodes,mean_return,return_se,violations_per_episode,success_rate" ] \
  || [ "$(grep -c ',1000,' "$run/cmp/final_eval.csv")" != 4 ] \
  || ! grep -q '| final policy over 1000 episodes: return |' "$run/cmp/summary.md" \
  || ! grep -q '"final_policy"' "$run/cmp/summary.json"; then
  echo "FAIL: kerb compare's final evaluation is missing from final_eval.csv or the summaries"; failures=$((failures + 1))
fi
final_return=$(awk -F, '$1 == "ppo" && $2 == 1 { print $4 }' "$run/cmp/final_eval.csv")
eval_return=$("$kerb" eval --checkpoint "$run/cmp/runs/ppo_seed1/checkpoints/final.kerbckpt" --episodes 1000 \
  | awk '/mean return/ { print $3 }')
if ! awk -v a="$final_return" -v b="$eval_return" 'BEGIN { d = a - b; exit !(a != "" && b != "" && d < 6e-4 && d > -6e-4) }'; then
  echo "FAIL: final_eval.csv's return of ppo seed 1 ($final_return) is not kerb eval's ($eval_return)"
  failures=$((failures + 1))
fi
expect 2 "already holds a comparison" -- compare --algos pcpo,ppo --out "$run/cmp" "${cmp[@]}"
expect 2 "started with other settings" -- compare --algos pcpo,ppo --out "$run/cmp" --resume "${cmp[@]}" \
  --set train.gamma=0.9
rm -rf "$run/cmp/runs/ppo_seed2"  # an interrupted comparison: --resume trains the missing run only
expect 0 "1 runs to train \(3 finished\)" -- compare --algos pcpo,ppo --out "$run/cmp" --resume --no-video "${cmp[@]}"
# Nothing left to train: the comparison is aggregated again, its final evaluation included.
rm "$run/cmp/final_eval.csv"
expect 0 "final evaluation of 4 final policies x 1000 episodes \(starts from seed 1\) in [0-9.]+ s" -- compare \
  --algos pcpo,ppo --out "$run/cmp" --resume --no-video --no-plots "${cmp[@]}"
if [ "$(grep -c ',1000,' "$run/cmp/final_eval.csv" 2>/dev/null)" != 4 ]; then
  echo "FAIL: kerb compare --resume did not evaluate the final policies again"; failures=$((failures + 1))
fi
# --final-eval-episodes 0 skips the evaluation and removes the final_eval.csv of an earlier one.
expect 0 "wrote .*cmp/curves.csv" -- compare --algos pcpo,ppo --out "$run/cmp" --resume --no-video --no-plots \
  --final-eval-episodes 0 "${cmp[@]}"
if [ -e "$run/cmp/final_eval.csv" ] || ! grep -q "The final policies were not evaluated" "$run/cmp/summary.md"; then
  echo "FAIL: kerb compare --final-eval-episodes 0 still evaluated"; failures=$((failures + 1))
fi
expect 2 "final-eval-episodes" -- compare --out "$run/cmp2" --epochs 1 --final-eval-episodes -1
plot=$(/usr/bin/python3 "$(dirname "$0")/../../scripts/plot_compare.py" "$run/cmp")
if ! grep -q "compare.png" <<<"$plot" || ! grep -q "trailing mean over 1 epoch (2 epochs / 50" <<<"$plot"; then
  echo "FAIL: scripts/plot_compare.py does not run alone on a finished comparison"; failures=$((failures + 1))
fi
# A long comparison (1500 epochs, synthetic curves) is drawn with a 30-epoch trailing mean.
mkdir -p "$run/long"
echo '{"task": "intersection", "algorithms": ["pcpo", "ppo"], "risk_limit": 5, "seeds": [1, 2], "epochs": 1500}' \
  >"$run/long/summary.json"
awk 'BEGIN {
  printf "algorithm,epoch,runs"; n = split("mean_return risk_estimate violations_per_episode success_rate", c, " ")
  for (i = 1; i <= n; i++) printf ",%s_mean,%s_std,%s_min,%s_max", c[i], c[i], c[i], c[i]; print ""
  for (a = 0; a < 2; a++) for (e = 1; e <= 1500; e++) {
    printf "%s,%d,2", a ? "ppo" : "pcpo", e; v = (e % 7) / 10
    printf ",%g,1,%g,%g,%g,1,%g,%g,%g,0.1,%g,%g,%g,0.1,%g,%g\n", -25 - v, -26 - v, -24 - v, 10 + v, 9, 11, \
      0.5 + v / 2, 0.4, 0.9, 0.3 + v / 2, 0.2, 0.7 }
}' >"$run/long/curves.csv"
plot=$(/usr/bin/python3 "$(dirname "$0")/../../scripts/plot_compare.py" "$run/long")
if ! grep -q "trailing mean over 30 epochs (1500 epochs / 50" <<<"$plot" || [ ! -s "$run/long/figures/collisions.png" ]; then
  echo "FAIL: scripts/plot_compare.py on 1500 epochs:"; echo "$plot" | sed 's/^/    /'; failures=$((failures + 1))
fi
# A run that fails (here: its config.toml cannot be written) stops the comparison with its log's end.
mkdir -p "$run/cmp_bad/runs/ppo_seed1/config.toml/x"
expect 2 "run ppo seed 1 .* failed with exit code 2; the end of .*train.log" -- compare --algos ppo --seeds 1 \
  --epochs 1 --out "$run/cmp_bad" --resume --no-video --set train.iterations_per_epoch=1
expect 2 "road file '/nonexistent.csv': cannot open" -- compare --out "$run/cmp3" --epochs 1 --set env.road=/nonexistent.csv
expect 2 "algos" -- compare --algos pcpo,sac --out "$run/cmp2" --epochs 1
# The summary's command names the preset as given (intersection and intersection_paper share a task).
expect 0 "wrote .*cmpp/curves.csv" -- compare --task intersection_paper --algos ppo --seeds 1 --epochs 1 \
  --out "$run/cmpp" --no-video --no-plots --final-eval-episodes 2 --set train.iterations_per_epoch=1
if ! grep -q "^Command: \`kerb compare --task intersection_paper " "$run/cmpp/summary.md"; then
  echo "FAIL: summary.md's command: $(grep '^Command' "$run/cmpp/summary.md")"; failures=$((failures + 1))
fi
expect 2 "excludes" -- compare --out "$run/cmp2" --epochs 1 --resume --force

# The command line guides a newcomer: kerb alone, kerb help and kerb --help list every verb on one
# line each and end with the main job; kerb help VERB is VERB --help; prose fits 80 columns.
verbs=(eval train compare clone inspect render validate keys help)
expect 0 "^Verbs:$" --
expect 0 "^  compare   Train every \(algorithm, seed\) pair and compare them: the main job$" -- help
expect 0 "^  .*kerb compare --task lane_keeping --algos pcpo,cpo,ppo --seeds 5 --out runs/compare$" -- --help
if [ "$("$kerb" 2>&1)" != "$("$kerb" help 2>&1)" ] || [ "$("$kerb" 2>&1)" != "$("$kerb" --help 2>&1)" ]; then
  echo "FAIL: kerb, kerb help and kerb --help should print the same list"; failures=$((failures + 1))
fi
listed=$("$kerb" help | sed -n '/^Verbs:$/,/^$/p' | sed '1d;$d')
for verb in "${verbs[@]}"; do
  if ! grep -Eq "^  $verb +[A-Z]" <<<"$listed"; then echo "FAIL: kerb help does not list $verb"; failures=$((failures + 1)); fi
done
if [ "$(wc -l <<<"$listed")" != "${#verbs[@]}" ]; then
  echo "FAIL: kerb help should list ${#verbs[@]} verbs on one line each:"; echo "$listed" | sed 's/^/    /'
  failures=$((failures + 1))
fi
for verb in "${verbs[@]}"; do
  if [ "$("$kerb" help "$verb" 2>&1)" != "$("$kerb" "$verb" --help 2>&1)" ]; then
    echo "FAIL: kerb help $verb differs from kerb $verb --help"; failures=$((failures + 1))
  fi
  # Commands to copy (they start with the program) are kept whole; everything else is wrapped.
  long=$("$kerb" help "$verb" | grep -vF -- "$kerb" | awk 'length > 80')
  if [ -n "$long" ]; then echo "FAIL: kerb help $verb has lines over 80 columns:"; echo "$long"; failures=$((failures + 1)); fi
done
long=$("$kerb" help | grep -vF -- "$kerb" | awk 'length > 80')
if [ -n "$long" ]; then echo "FAIL: kerb help has lines over 80 columns:"; echo "$long"; failures=$((failures + 1)); fi
expect 0 "^Usage: .*kerb compare \[OPTIONS\]" -- help compare
expect 2 "^kerb: unknown command 'comprae'. Did you mean 'compare'\? Run \`.*kerb help\` for the list.$" -- help comprae
# A misspelt verb or option is named with the closest one; every unknown option comes before the
# error that stopped the parse (here, the missing --out), and each ends where to read the options.
expect 2 "^kerb: unknown command 'trian'. Did you mean 'train'\? Run \`.*kerb help\` for the list.$" -- trian
expect 2 "^kerb: unknown command 'frobnicate'. Run \`.*kerb help\` for the list.$" -- frobnicate --out x
out=$("$kerb" compare --frob --sed 3 --jbos=2 2>&1); rc=$?
want="kerb compare: unknown option '--frob'.
kerb compare: unknown option '--sed'. Did you mean '--set'?
kerb compare: unknown option '--jbos'. Did you mean '--jobs'?
kerb compare: --out is required
Run \`$kerb help compare\` for the options of kerb compare."
if [ "$rc" != 2 ] || [ "$out" != "$want" ]; then
  echo "FAIL: kerb compare --frob --sed 3 --jbos=2 (exit $rc) should report the unknown options first:"
  echo "$out" | sed 's/^/    /'; failures=$((failures + 1))
else
  echo "ok: kerb compare reports every unknown option before the missing --out"
fi
expect 2 "^kerb compare: unknown option '--frob'.$" -- compare --frob
expect 2 "^kerb eval: unexpected argument 'extra'.$" -- eval extra
expect 2 "^kerb: unknown option '--hlep'. Did you mean '--help'\?$" -- --hlep
# Every preset a verb's --task offers, it runs (briefly: the flags below; OUT is a fresh path).
declare -A briefly=(
  [eval]="--episodes 1"
  [train]="--epochs 1 --set train.iterations_per_epoch=1 --out OUT"
  [compare]="--algos ppo --seeds 1 --epochs 1 --set train.iterations_per_epoch=1 --final-eval-episodes 1 --no-video --no-plots --out OUT"
  [clone]="--rounds 0 --episodes 2 --fit-epochs 1 --eval-episodes 2 --out OUT"
  [render]="--width 64 --height 64 --set env.max_episode_steps=5 --out OUT.mp4"
  [validate]="--speeds 50 --no-plots --out OUT"
)
mkdir -p "$run/offered"
for verb in "${!briefly[@]}"; do
  offered=$("$kerb" help "$verb" | sed -n '/^  --task /,/^  -/p' | sed '$d' | tr -s ' \n' ' ' |
    sed -n 's/.*One of: \([^.]*\)\..*/\1/p' | tr -d ',')
  if [ -z "$offered" ]; then echo "FAIL: kerb help $verb lists no --task choices"; failures=$((failures + 1)); fi
  for preset in $offered; do
    # shellcheck disable=SC2206  # the flags are words
    flags=(${briefly[$verb]//OUT/$run/offered/${verb}_$preset})
    out=$("$kerb" "$verb" --task "$preset" "${flags[@]}" 2>&1)
    rc=$?
    if [ "$rc" != 0 ]; then
      echo "FAIL: kerb $verb offers --task $preset, which exits $rc:"; echo "$out" | tail -3; failures=$((failures + 1))
    else
      echo "ok: kerb $verb --task $preset, as offered"
    fi
  done
done
# --seed is one option in every verb: the same type, range and refusal.
for verb in eval train clone render validate; do
  line=$("$kerb" help "$verb" | sed -n '/^  --seed /,/^  -/p' | sed '$d' | tr -s ' \n' ' ')
  if ! grep -q "^ --seed INT .* From 0 to 9223372036854775807\." <<<"$line"; then
    echo "FAIL: kerb $verb's --seed: $line"; failures=$((failures + 1))
  fi
done
expect 2 "'9223372036854775808' is not a seed: give an integer from 0 to 9223372036854775807" -- eval --seed 9223372036854775808
expect 2 "'9223372036854775808' is not a seed" -- render --out "$run/bad.mp4" --seed 9223372036854775808
# Every example the help gives is a command that works: run (in this order, so that the later ones
# find the run that train's example writes) from a fresh folder, shortened by the flags below.
declare -A shorter=(
  [train]="--epochs 1 --set train.iterations_per_epoch=1"
  [compare]="--epochs 1 --set train.iterations_per_epoch=1 --final-eval-episodes 2 --no-video --no-plots"
  [clone]="--rounds 0 --episodes 2 --fit-epochs 1 --eval-episodes 2"
  [render]="--width 64 --height 64 --set env.max_episode_steps=10"
  [validate]="--speeds 50 --no-plots"
)
examples=$(for verb in "" "${verbs[@]}"; do "$kerb" help $verb; done |
  awk -v p="  $kerb " 'index($0, p) == 1 { print substr($0, length(p) + 1) }' | awk '!seen[$0]++')
mkdir -p "$run/examples"
for verb in train compare clone eval inspect render validate; do
  if ! grep -q "^$verb " <<<"$examples"; then echo "FAIL: kerb help $verb gives no example"; failures=$((failures + 1)); fi
  while read -r -a args; do
    [ "${args[0]:-}" = "$verb" ] || continue
    # shellcheck disable=SC2206  # the shortening flags are words
    extra=(${shorter[$verb]:-})
    out=$(cd "$run/examples" && "$kerb" "${args[@]}" "${extra[@]}" 2>&1)
    rc=$?
    if [ "$rc" != 0 ]; then
      echo "FAIL: the help's example 'kerb ${args[*]}' (with ${extra[*]:-nothing}) exits $rc:"; echo "$out" | tail -5
      failures=$((failures + 1))
    else
      echo "ok: the help's example kerb ${args[*]}"
    fi
  done <<<"$examples"
done

if [ "$failures" -gt 0 ]; then
  echo "$failures CLI check(s) failed"
  exit 1
fi
echo "all CLI checks passed"
