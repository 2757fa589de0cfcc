#!/usr/bin/env bash
# Install what pfem-granular needs (Debian 12, as root), configure and build
# it (Release) in ./build. Usage: contrib/install.sh [build-dir]
set -euo pipefail
cd "$(dirname "$0")/.."
build_dir=${1:-build}

packages="libdeal.ii-dev libcgal-dev libeigen3-dev numdiff cmake g++ make python3 python3-matplotlib time"
missing=""
for p in $packages; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing="$missing $p"
done
if [ -n "$missing" ]; then
  echo "installing:$missing"
  apt-get update -q
  DEBIAN_FRONTEND=noninteractive apt-get install -y -q $missing
fi

cmake -S . -B "$build_dir" -DCMAKE_BUILD_TYPE=Release
cmake --build "$build_dir" -j "$(nproc)" --target step-pfem
