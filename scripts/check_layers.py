#!/usr/bin/python3
"""Fails when an #include crosses the layer order in the wrong direction (docs/architecture.md).

Each folder below may include its own headers and those of the folders it is allowed to see:
the engine's layers in common/ in order (a layer sees the layers above it in LAYERS), then the
client library, the RL agents, the benchmarks and the command line, and the two servers, which
see the engine only. gRPC (grpcpp/, the generated rtdiff/v1/ headers) appears in common/rpc and
above only. Tests and deploy files are not checked.

    /usr/bin/python3 scripts/check_layers.py [repo_root]

Prints every violation as FILE:LINE: ... and exits 1 if there is any, 0 otherwise.
"""
import os
import re
import sys

# The engine's layers, lowest first.
LAYERS = [
    "common/base", "common/runtime", "common/data", "common/env", "common/model",
    "common/diffusion", "common/checkpoint", "common/ood", "common/synthesis", "common/analysis",
    "common/rpc",
]
ALLOWED = {layer: LAYERS[: i + 1] for i, layer in enumerate(LAYERS)}
ALLOWED["client/lib"] = LAYERS + ["client/lib"]
ALLOWED["client/rl"] = ALLOWED["client/lib"] + ["client/rl"]
ALLOWED["bench"] = ALLOWED["client/rl"] + ["bench"]
ALLOWED["client/cli"] = ALLOWED["bench"] + ["client/cli"]
ALLOWED["server"] = LAYERS + ["server"]
ALLOWED["worker"] = LAYERS + ["worker"]
PROJECT_ROOTS = ("common/", "client/", "bench/", "server/", "worker/", "tests/", "proto/")
GRPC_FROM = LAYERS.index("common/rpc")
INCLUDE = re.compile(r'^\s*#\s*include\s*[<"]([^">]+)[">]')


def folder_of(path):
    """The checked folder a project path belongs to, or None."""
    best = None
    for f in ALLOWED:
        if path.startswith(f + "/") and (best is None or len(f) > len(best)):
            best = f
    return best


def check(root):
    problems = []
    for top in ("common", "client", "bench", "server", "worker"):
        for dirpath, _, files in os.walk(os.path.join(root, top)):
            for name in sorted(files):
                if not name.endswith((".h", ".cc")):
                    continue
                path = os.path.relpath(os.path.join(dirpath, name), root)
                here = folder_of(path)
                if here is None:
                    problems.append(f"{path}:1: not in any layer of scripts/check_layers.py")
                    continue
                with open(os.path.join(root, path), encoding="utf-8") as f:
                    lines = f.readlines()
                for n, line in enumerate(lines, 1):
                    m = INCLUDE.match(line)
                    if not m:
                        continue
                    inc = m.group(1)
                    grpc = inc.startswith(("grpcpp/", "grpc/", "rtdiff/v1/"))
                    if grpc and here in LAYERS and LAYERS.index(here) < GRPC_FROM:
                        problems.append(f"{path}:{n}: includes {inc}, but gRPC starts at common/rpc")
                        continue
                    if not inc.startswith(PROJECT_ROOTS):
                        continue
                    there = folder_of(inc)
                    if there is None or there not in ALLOWED[here]:
                        problems.append(f"{path}:{n}: {here} may not include {inc} "
                                        f"({there or 'outside the layers'}); "
                                        f"it sees {', '.join(ALLOWED[here])}")
    return problems


def main():
    root = sys.argv[1] if len(sys.argv) > 1 else os.path.join(os.path.dirname(__file__), "..")
    problems = check(os.path.abspath(root))
    for p in problems:
        print(p)
    if problems:
        print(f"check_layers: {len(problems)} include(s) against the layer order", file=sys.stderr)
        return 1
    print("check_layers: every include follows the layer order")
    return 0


if __name__ == "__main__":
    sys.exit(main())
