#!/usr/bin/env bash
# Regenerate the checked-in reference outputs tests/NAME.output from a fresh
# run of each test. Read the diff (git diff tests/) before committing it: a
# reference output is the known answer that the test checks.
# Usage: contrib/update_reference_outputs.sh [build-dir] [test-name-regex]
set -euo pipefail
cd "$(dirname "$0")/.."
build_dir=${1:-build}
regex=${2:-.}
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
for ref in tests/*.output; do
  name=$(basename "$ref" .output)
  echo "$name" | grep -qE "$regex" || continue
  rm -rf "$build_dir/tests/$name.release"; mkdir -p "$build_dir/tests/$name.release"
  (cd "$build_dir" && ctest -R "^tests/$name.release$" > /dev/null) || true
  produced="$build_dir/tests/$name.release/output"
  [ -f "$produced" ] || produced="$build_dir/tests/$name.release/failing_output"
  if [ -f "$produced" ]; then
    cp "$produced" "$ref"
    echo "updated $ref"
  else
    echo "no output for $name (build failed?)" >&2
  fi
done
