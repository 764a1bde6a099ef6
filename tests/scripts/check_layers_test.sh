#!/usr/bin/env bash
# scripts/check_layers.py passes on the tree and fails, naming file and line, on a copy with one
# upward include (common/base including common/synthesis) and one gRPC include below common/rpc.
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
/usr/bin/python3 "$root/scripts/check_layers.py" "$root"
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
mkdir -p "$tmp/common/base" "$tmp/common/model" "$tmp/common/synthesis"
echo '#include "common/synthesis/synthesizer.h"' > "$tmp/common/base/rng.cc"
printf '#include "common/base/rng.h"\n#include <grpcpp/grpcpp.h>\n' > "$tmp/common/model/normalizer.cc"
echo '#include "common/model/normalizer.h"' > "$tmp/common/synthesis/synthesizer.cc"
if out="$(/usr/bin/python3 "$root/scripts/check_layers.py" "$tmp")"; then
  echo "check_layers.py accepted an upward include:" >&2; echo "$out" >&2; exit 1
fi
grep -q '^common/base/rng.cc:1: common/base may not include common/synthesis/synthesizer.h' <<< "$out"
grep -q '^common/model/normalizer.cc:2: includes grpcpp/grpcpp.h' <<< "$out"
[ "$(wc -l <<< "$out")" = 2 ] || { echo "expected exactly 2 problems:" >&2; echo "$out" >&2; exit 1; }
echo "check_layers_test: ok"
