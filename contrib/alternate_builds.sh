#!/usr/bin/env bash
# Time two builds of step-pfem on one scene in alternating runs (A, B, A, B,
# ...), one run at a time, so that the VM's slow spells hit both alike.
# Prints per run: the md5 of time_series.csv (the same bits or not), the
# Delaunay phase (which most changes leave alone: a control for the
# machine's speed), the assembly, the linear solves and the total [s].
# Usage: contrib/alternate_builds.sh BUILD_A BUILD_B THREADS PAIRS OUTDIR SCENE.prm [more step-pfem arguments]
set -euo pipefail
if [ $# -lt 6 ]; then
  sed -n '2,7p' "$0" >&2
  exit 1
fi
build_a=$(realpath "$1"); build_b=$(realpath "$2"); threads=$3; pairs=$4; out=$(realpath -m "$5")
shift 5
phase() { grep "^$1" "$2/timing.csv" | cut -d, -f2 | xargs printf "%.2f"; }
for pair in $(seq "$pairs"); do
  for build in A B; do
    binary=$build_a/step-pfem; [ $build = B ] && binary=$build_b/step-pfem
    dir=$out/$build-$pair
    mkdir -p "$dir"
    DEAL_II_NUM_THREADS=$threads "$binary" "$@" --quiet --overwrite --set "Output/Timing=true" \
      --set "Output/VTU interval=0" --set "Output/Directory=$dir" > "$dir.log" 2>&1
    echo "pair $pair build $build md5=$(md5sum < "$dir/time_series.csv" | cut -c1-8)" \
      "delaunay=$(phase '1 Del' "$dir") assembly=$(phase '3b' "$dir")" \
      "solve=$(phase '3c' "$dir") total=$(phase total "$dir")"
  done
done
