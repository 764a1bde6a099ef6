#!/usr/bin/python3
"""Fails when an #include crosses the layer order in the wrong direction (docs/architecture.md).

Each folder below may include its own headers and those of the folders it is allowed to see:
the engine's layers in common/ in order (a layer sees the layers above it in LAYERS), then the
client library, the RL agents, the benchmarks and the command line, and the two servers, which
see the engine only. gRPC (grpcpp/, the generated rtdiff/v1/ headers) appears in common/rpc and
above only. Tests and deploy files are not checked.

    /usr/bin/python3 scripts/check_layers.py [repo_root]

The CMake targets are checked the same way (rtdiff_cc_library and rtdiff_cc_binary calls in
every CMakeLists.txt outside tests/): a target depends only on targets of folders its own folder
may see; it names as a direct dependency every project target whose headers its files include
(not only through another target); and every project target and every library of EXTERNAL it
links is used by an include of its files. A header belongs to the target that compiles its .cc,
a header without one to the first target of its folder.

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
ALLOWED["client/bench"] = ALLOWED["client/rl"] + ["client/bench"]
ALLOWED["client/cli"] = ALLOWED["client/bench"] + ["client/cli"]
ALLOWED["server"] = LAYERS + ["server"]
ALLOWED["worker"] = LAYERS + ["worker"]
PROJECT_ROOTS = ("common/", "client/", "server/", "worker/", "tests/", "proto/")
GRPC_FROM = LAYERS.index("common/rpc")
INCLUDE = re.compile(r'^\s*#\s*include\s*[<"]([^">]+)[">]')
TARGET_CALL = re.compile(r'\b(rtdiff_cc_library|rtdiff_cc_binary)\s*\(([^)]*)\)', re.S)
TARGET_KEYWORDS = {"NAME", "SRCS", "DEPS", "PUBLIC_DEPS", "OUTPUT_NAME"}
# Libraries outside the project whose use shows in an include: (include prefix, dependency).
EXTERNAL = [
    ("H5Cpp.h", "hdf5::hdf5_cpp"), ("hdf5.h", "hdf5::hdf5"), ("mujoco/", "mujoco::mujoco"),
    ("torch/", "${TORCH_LIBRARIES}"), ("ATen/", "${TORCH_LIBRARIES}"),
    ("c10/", "${TORCH_LIBRARIES}"), ("spdlog/", "spdlog::spdlog"),
    ("prometheus/", "prometheus-cpp::core"), ("CLI/", "CLI11::CLI11"), ("zlib.h", "ZLIB::ZLIB"),
    ("Eigen/", "Eigen3::Eigen"), ("openssl/", "OpenSSL::Crypto"),
    ("nlohmann/", "nlohmann_json::nlohmann_json"),
    ("grpcpp/ext/proto_server_reflection_plugin.h", "gRPC::grpc++_reflection"),
    ("rtdiff/v1/", "rtdiff::proto"),
]


def folder_of(path):
    """The checked folder a project path belongs to, or None."""
    best = None
    for f in ALLOWED:
        if path.startswith(f + "/") and (best is None or len(f) > len(best)):
            best = f
    return best


def check(root):
    problems = []
    for top in ("common", "client", "server", "worker"):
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


def includes_of(root, path):
    """(line number, included path) of every #include in a file of the tree."""
    with open(os.path.join(root, path), encoding="utf-8") as f:
        return [(n, m.group(1)) for n, line in enumerate(f, 1) if (m := INCLUDE.match(line))]


def cmake_targets(root):
    """Every rtdiff_cc_library / rtdiff_cc_binary call outside tests/, as a dict."""
    found = []
    for dirpath, dirs, files in os.walk(root):
        rel = os.path.relpath(dirpath, root)
        if rel != "." and (rel.split(os.sep)[0] in ("tests", "build") or rel.startswith(".")):
            dirs[:] = []
            continue
        dirs.sort()
        if "CMakeLists.txt" not in files:
            continue
        cmake = os.path.join(rel, "CMakeLists.txt") if rel != "." else "CMakeLists.txt"
        with open(os.path.join(root, cmake), encoding="utf-8") as f:
            text = re.sub(r"#[^\n]*", "", f.read())
        for m in TARGET_CALL.finditer(text):
            fields, key = {}, None
            for token in m.group(2).split():
                if token in TARGET_KEYWORDS:
                    key = token
                    fields.setdefault(key, [])
                elif key:
                    fields[key].append(token)
            found.append({
                "name": fields["NAME"][0], "folder": rel, "library": m.group(1) == "rtdiff_cc_library",
                "where": f"{cmake}:{text[:m.start()].count(chr(10)) + 1}",
                "srcs": [os.path.join(rel, s) for s in fields.get("SRCS", [])],
                "deps": fields.get("DEPS", []) + fields.get("PUBLIC_DEPS", []),
            })
    return found


def check_cmake(root):
    targets = cmake_targets(root)
    libraries = {"rtdiff::" + t["name"][len("rtdiff_"):]: t for t in targets if t["library"]}
    owner = {}  # header path → the dependency name of the library it belongs to
    for dep, t in libraries.items():
        for src in t["srcs"]:
            owner[src[:-3] + ".h"] = dep
    first_of_folder = {}
    for dep, t in libraries.items():
        first_of_folder.setdefault(t["folder"], dep)
    def owner_of(header):
        if header in owner:
            return owner[header]
        return first_of_folder.get(os.path.dirname(header))

    problems = []
    for t in targets:
        me = "rtdiff::" + t["name"][len("rtdiff_"):] if t["library"] else None
        here = folder_of(t["folder"] + "/x")
        # The target's files: its sources, their headers, and the header-only headers it owns.
        files, queue = set(), [s for s in t["srcs"]]
        queue += [s[:-3] + ".h" for s in t["srcs"] if os.path.exists(os.path.join(root, s[:-3] + ".h"))]
        needed, used_external = {}, set()
        while queue:
            path = queue.pop()
            if path in files or not os.path.exists(os.path.join(root, path)):
                continue
            files.add(path)
            for n, inc in includes_of(root, path):
                for prefix, dep in EXTERNAL:
                    if inc.startswith(prefix):
                        used_external.add(dep)
                if not inc.startswith(PROJECT_ROOTS) or inc.startswith("proto/"):
                    continue
                dep = owner_of(inc)
                if dep is None:
                    continue
                if dep == me or (me is None and inc in t["srcs"]):
                    queue.append(inc)
                else:
                    needed.setdefault(dep, f"{path}:{n}")
        for dep in t["deps"]:
            if dep in libraries:
                there = libraries[dep]["folder"]
                if here is not None and there not in ALLOWED[here]:
                    problems.append(f"{t['where']}: {t['name']} ({here}) may not depend on {dep} "
                                    f"({there}); it sees {', '.join(ALLOWED[here])}")
                elif dep not in needed:
                    problems.append(f"{t['where']}: {t['name']} links {dep} but includes none of "
                                    f"its headers")
            elif any(dep == d for _, d in EXTERNAL) and dep not in used_external:
                problems.append(f"{t['where']}: {t['name']} links {dep} but includes none of its "
                                f"headers")
        for dep, at in sorted(needed.items()):
            if dep not in t["deps"]:
                problems.append(f"{t['where']}: {t['name']} includes a header of {dep} ({at}) but "
                                f"does not name {dep} among its dependencies")
    return problems


def main():
    root = sys.argv[1] if len(sys.argv) > 1 else os.path.join(os.path.dirname(__file__), "..")
    problems = check(os.path.abspath(root))
    cmake_problems = check_cmake(os.path.abspath(root))
    for p in problems + cmake_problems:
        print(p)
    if problems or cmake_problems:
        print(f"check_layers: {len(problems)} include(s) against the layer order, "
              f"{len(cmake_problems)} CMake dependency problem(s)", file=sys.stderr)
        return 1
    print("check_layers: every include follows the layer order and every CMake target names "
          "what it includes")
    return 0


if __name__ == "__main__":
    sys.exit(main())
