#!/bin/sh
# Run control of the real binary, on the short dam break:
#  1. a run refuses to write into a directory that holds another run's results,
#     to continue a run with another scene (here: another Remeshing/Alpha),
#     and to continue from a truncated checkpoint;
#  2. a run stopped after STOP_STEP steps (Maximum steps; default 20) and
#     continued with --restart
#     gives exactly the time series and summary of the uninterrupted run,
#     and a wall time that includes the first part's;
#  3. progress lines go to stderr (with an ETA); --quiet silences them.
# Usage: run_control.sh STEP_PFEM SCENE.prm [MORE.prm ...] (in an empty
# working directory); further parameter files are read after the scene.
set -e
binary=$1
shift # the parameter files: "$@"
stop=${STOP_STEP:-20}
fail() { echo "run_control: $*" >&2; exit 1; }
rm -rf full split quiet
# (the scene sets Output/Overwrite = true for its own test; the refusal run
# below sets it back to false)

"$binary" "$@" --set Output/Directory=full --set "Output/Checkpoint interval=7" \
  --set "Output/Print interval=10" \
  > full.log 2> full.err
grep -q "ETA" full.err || fail "no progress line with an ETA on stderr"

"$binary" "$@" --set Output/Directory=split --set "Output/Checkpoint interval=7" \
  --set "Time stepping/Maximum steps=$stop" > split1.log 2>&1
if "$binary" "$@" --set Output/Directory=split --set Output/Overwrite=false > refused.log 2> refused.err; then
  fail "a second run wrote into the first run's directory"
fi
grep -q "holds the results of another run" refused.err || fail "unclear refusal: $(cat refused.err)"
test "$(wc -l < refused.err)" -eq 1 || fail "refusal is not one line"

cp split/time_series.csv split_before_refusal.csv
if "$binary" "$@" --set Output/Directory=split --set "Remeshing/Alpha=1.234" --restart \
  > changed.log 2> changed.err; then
  fail "a restart with another Remeshing/Alpha continued the run"
fi
grep -q "Remeshing/Alpha = 1.234 (was .*) differs from the run being continued" changed.err ||
  fail "unclear refusal of a changed scene: $(cat changed.err)"
test "$(wc -l < changed.err)" -eq 1 || fail "refusal of a changed scene is not one line"
cmp split_before_refusal.csv split/time_series.csv || fail "the refused restart changed the time series"

cp split/checkpoint.bin checkpoint.saved
head -c 1000 checkpoint.saved > split/checkpoint.bin
if "$binary" "$@" --set Output/Directory=split --restart > damaged.log 2> damaged.err; then
  fail "a restart from a truncated checkpoint continued the run"
fi
grep -q "checkpoint.bin' is truncated or damaged" damaged.err ||
  fail "unclear refusal of a truncated checkpoint: $(cat damaged.err)"
test "$(wc -l < damaged.err)" -eq 1 || fail "refusal of a truncated checkpoint is not one line"
cp checkpoint.saved split/checkpoint.bin

value() { awk -F, -v name="$1" '$1 == name { print $2 }' "$2"; }
first_part=$(value wall_time_s split/summary.csv)
"$binary" "$@" --set Output/Directory=split --set "Output/Checkpoint interval=7" \
  --set Output/Timing=true --restart > split2.log 2>&1
grep -q "continued from step $stop" split2.log || fail "restart did not start at step $stop"
cmp full/time_series.csv split/time_series.csv || fail "time series differ after restart"
grep -v wall_time full/summary.csv > full_summary.csv
grep -v wall_time split/summary.csv > split_summary.csv
cmp full_summary.csv split_summary.csv || fail "summaries differ after restart"
# The continued run's wall time includes the first part's, up to the
# checkpoint (at least a fifth of it), not only its own (timing.csv's total).
awk -v all="$(value wall_time_s split/summary.csv)" -v own="$(value total split/timing.csv)" \
    -v first="$first_part" 'BEGIN { exit !(all - own > 0.2 * first) }' ||
  fail "the wall time of the continued run leaves out its first part"

"$binary" "$@" --set Output/Directory=quiet --set "Output/Print interval=1" --quiet > quiet.log 2> quiet.err
test ! -s quiet.err || fail "--quiet printed on stderr"
echo "run_control: refusals, restart and progress as expected"
