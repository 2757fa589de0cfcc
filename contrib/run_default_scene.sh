#!/usr/bin/env bash
# Install, build and run the default scene (the dam break) into ./output.
set -euo pipefail
cd "$(dirname "$0")/.."
contrib/install.sh build
build/step-pfem prm/dam_break.prm
