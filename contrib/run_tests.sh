#!/usr/bin/env bash
# Install, build and run the whole test suite with ctest.
# Usage: contrib/run_tests.sh [build-dir]
set -euo pipefail
cd "$(dirname "$0")/.."
build_dir=${1:-build}
contrib/install.sh "$build_dir"
# deal.II's test macros launch through MPI; Open MPI refuses root otherwise.
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
export OMPI_MCA_rmaps_base_oversubscribe=1
cd "$build_dir"
ctest -j "$(nproc)" --output-on-failure
