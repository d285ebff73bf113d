#!/usr/bin/env bash
# Build OMSimulator from a source checkout and pack it as the tests' prebuilt copy, for
# machines where tests/third_party/omsimulator/omsimulator-linux64.tar.xz does not run.
#
#   git clone --recurse-submodules https://github.com/OpenModelica/OMSimulator.git SRC
#   git -C SRC checkout acb56d9d && git -C SRC submodule update --init --recursive
#   scripts/build_omsimulator.sh SRC [OUT.tar.xz]
#
# Needs cmake, gcc/g++, make, libcurl and ICU headers (Debian: cmake build-essential
# libcurl4-openssl-dev libicu-dev), about 40 minutes on 2 cores. Then either replace the
# tarball (and its SHA-256 in tests/cosim/oms_harness.py) or point the tests at the result:
#   CPGBLOCKS_OMSIMULATOR=SRC/install ./scripts/test.sh
set -euo pipefail
if [ $# -lt 1 ] || [ ! -f "$1/CMakeLists.txt" ]; then
  echo "usage: $0 OMSIMULATOR_SOURCE_CHECKOUT [OUT.tar.xz]" >&2
  echo "  (a checkout of github.com/OpenModelica/OMSimulator with its submodules)" >&2
  exit 2
fi
src=$(cd "$1" && pwd)
out=${2:-$PWD/omsimulator-linux64.tar.xz}
jobs=$(nproc 2>/dev/null || echo 2)
cmake -S "$src" -B "$src/build" -DCMAKE_BUILD_TYPE=Release -DCMAKE_INSTALL_PREFIX="$src/install"
cmake --build "$src/build" --parallel "$jobs" --target install
test -f "$src/install/lib/x86_64-linux-gnu/OMSimulator/__init__.py" \
  || { echo "$0: no install/lib/x86_64-linux-gnu/OMSimulator after the build" >&2; exit 1; }
tmp="$out.part"
tar -C "$src" -cJf "$tmp" install
mv "$tmp" "$out"
sha256sum "$out"
