#!/usr/bin/env bash
# scripts/check_layers.py passes on the tree and fails, naming file and line, on a copy with one
# upward include (common/base including common/synthesis) and one gRPC include below common/rpc,
# and on three CMake targets: one that depends upward, one that includes a header of a target it
# does not name, one that links a library it never includes.
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
/usr/bin/python3 "$root/scripts/check_layers.py" "$root"
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
mkdir -p "$tmp/common/base" "$tmp/common/model" "$tmp/common/synthesis"
echo '#include "common/synthesis/synthesizer.h"' > "$tmp/common/base/rng.cc"
printf '#include "common/base/rng.h"\n#include <grpcpp/grpcpp.h>\n' > "$tmp/common/model/normalizer.cc"
echo '#include "common/model/normalizer.h"' > "$tmp/common/synthesis/synthesizer.cc"
echo 'rtdiff_cc_library(NAME rtdiff_base SRCS rng.cc PUBLIC_DEPS rtdiff::synthesis)' \
  > "$tmp/common/base/CMakeLists.txt"
echo 'rtdiff_cc_library(NAME rtdiff_model SRCS normalizer.cc)' > "$tmp/common/model/CMakeLists.txt"
printf '# a comment (ignored)\nrtdiff_cc_library(NAME rtdiff_synthesis\n  SRCS synthesizer.cc\n  DEPS rtdiff::model mujoco::mujoco)\n' \
  > "$tmp/common/synthesis/CMakeLists.txt"
if out="$(/usr/bin/python3 "$root/scripts/check_layers.py" "$tmp")"; then
  echo "check_layers.py accepted an upward include:" >&2; echo "$out" >&2; exit 1
fi
grep -q '^common/base/rng.cc:1: common/base may not include common/synthesis/synthesizer.h' <<< "$out"
grep -q '^common/model/normalizer.cc:2: includes grpcpp/grpcpp.h' <<< "$out"
grep -q '^common/base/CMakeLists.txt:1: rtdiff_base (common/base) may not depend on rtdiff::synthesis' <<< "$out"
grep -q '^common/model/CMakeLists.txt:1: rtdiff_model includes a header of rtdiff::base (common/model/normalizer.cc:1)' <<< "$out"
grep -q '^common/synthesis/CMakeLists.txt:2: rtdiff_synthesis links mujoco::mujoco but includes none' <<< "$out"
[ "$(wc -l <<< "$out")" = 5 ] || { echo "expected exactly 5 problems:" >&2; echo "$out" >&2; exit 1; }
echo "check_layers_test: ok"
