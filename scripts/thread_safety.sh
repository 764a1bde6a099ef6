#!/usr/bin/env bash
# Clang's -Wthread-safety over every file that carries ABSL_GUARDED_BY / ABSL_*_LOCKS_REQUIRED
# annotations (server/, worker/), as errors. Compiles those objects only (no linking, no LibTorch
# translation units), in its own build directory:
#
#   bash scripts/thread_safety.sh [build_dir]        (default build-thread-safety)
set -euo pipefail
cd "$(dirname "$0")/.."
BUILD_DIR="${1:-build-thread-safety}"
mkdir -p "$BUILD_DIR"
cmake -S . -B "$BUILD_DIR" -DCMAKE_CXX_COMPILER=clang++-14 -DCMAKE_C_COMPILER=clang-14 \
  -DRTDIFF_BUILD_TESTS=OFF -DCMAKE_CXX_FLAGS="-Werror=thread-safety" > "$BUILD_DIR/configure.log" ||
  { cat "$BUILD_DIR/configure.log" >&2; exit 1; }
cmake --build "$BUILD_DIR" -j"$(nproc)" --target rtdiff_proto
files=$(grep -l -E 'ABSL_(GUARDED_BY|EXCLUSIVE_LOCKS_REQUIRED|LOCKS_EXCLUDED)' server/*.cc server/*.h \
  worker/*.cc worker/*.h | sed -E 's/\.h$/.cc/' | sort -u)
for f in $files; do
  [ -f "$f" ] || continue
  dir="${f%/*}"
  # The Makefile generator has a target per object: <dir>/<file>.o in the folder's Makefile.
  make -C "$BUILD_DIR/$dir" "${f#*/}.o" > /dev/null
  echo "thread-safety: $f ok"
done
