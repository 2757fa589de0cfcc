#!/usr/bin/env bash
# Install, build and run the default scene (the dam break) into
# ./output/dam_break, replacing the results of an earlier run of it.
set -euo pipefail
cd "$(dirname "$0")/.."
contrib/install.sh build
build/step-pfem prm/dam_break.prm --overwrite
