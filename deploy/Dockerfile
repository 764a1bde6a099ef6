# syntax=docker/dockerfile:1
# ^ BuildKit front end: needed for the RUN --mount=type=cache below (Docker >= 23 uses BuildKit by
#   default; older Dockers need DOCKER_BUILDKIT=1).
#
# rtdiff service image: rtdiff-coordinator, rtdiff-worker and the rtdiff CLI on Debian 12.
# Build from the repository root (the context must be the whole source tree):
#
#   docker build -f deploy/Dockerfile -t rtdiff:0.1.0 .
#
# The image has no entrypoint and no model: run the binary you want, e.g.
#
#   docker run --rm -p 50051:50051 -v /path/to/repo:/models:ro rtdiff:0.1.0 \
#     rtdiff-coordinator --listen 0.0.0.0:50051 --model-repo /models --metrics-listen 0.0.0.0:8080
#   docker run --rm rtdiff:0.1.0 rtdiff-worker --coordinator HOST:50051 --threads 2 \
#     --cache-dir /var/cache/rtdiff --health-listen 0.0.0.0:50052 --metrics-listen 0.0.0.0:8080
#
# See deploy/README.md. This file was written without a Docker daemon and has not been built.

############################################################################## build stage
FROM debian:12 AS build

# The build packages of scripts/setup.sh, minus python3-h5py/numpy/matplotlib (used only by
# `rtdiff analyze --plot` and a few scripts; the CMake build never runs Python). libgtest-dev
# stays so that --build-arg RTDIFF_BUILD_TESTS=ON works. Installed the way setup.sh does, i.e.
# WITH recommended packages: that is the environment the build is known to work in, and this
# stage is thrown away, so its size does not matter. libopenblas0-pthread comes first so that
# apt does not satisfy LibTorch's "libblas3 | libblas.so.3" with the 40x slower reference BLAS.
RUN apt-get update \
 && DEBIAN_FRONTEND=noninteractive apt-get install -y \
      build-essential cmake ccache pkg-config \
      libopenblas0-pthread libtorch-dev \
      libgrpc++-dev protobuf-compiler-grpc libprotobuf-dev protobuf-compiler \
      libeigen3-dev libabsl-dev libspdlog-dev libgtest-dev nlohmann-json3-dev \
      libmujoco-dev libqhull-dev libhdf5-dev libcli11-dev prometheus-cpp-dev \
 && rm -rf /var/lib/apt/lists/*

WORKDIR /src
COPY . .

# OFF: the test suite is not shipped, so do not spend compile time on it.
ARG RTDIFF_BUILD_TESTS=OFF
# Parallel compile jobs. Translation units that include LibTorch headers are memory-hungry; lower
# this (--build-arg JOBS=2) if the compiler gets OOM-killed.
ARG JOBS=4

# Release, as opposed to setup.sh's RelWithDebInfo default: no debug info in the shipped binaries.
# CMakeLists.txt finds ccache by itself; the cache mount keeps its cache between image builds
# (it is not part of any layer).
RUN --mount=type=cache,target=/root/.cache/ccache \
    cmake -S . -B /src/build -DCMAKE_BUILD_TYPE=Release -DRTDIFF_BUILD_TESTS=${RTDIFF_BUILD_TESTS} \
 && cmake --build /src/build -j"${JOBS}" --target rtdiff rtdiff-coordinator rtdiff-worker \
 # strip: Release has no -g, but this also drops the symbol tables (smaller image).
 && strip /src/build/bin/rtdiff /src/build/bin/rtdiff-coordinator /src/build/bin/rtdiff-worker

############################################################################## runtime stage
FROM debian:12 AS runtime

# Runtime libraries only: the Debian packages that own the shared libraries the three binaries
# link directly (readelf -d NEEDED, mapped with dpkg -S; their own dependencies bring the rest of
# the ~340-library ldd closure, checked against `apt-cache depends --recurse`). libc6, libstdc++6
# and libgcc-s1 are already in debian:12.
#   libopenblas0-pthread            BLAS/LAPACK for LibTorch (listed first and on purpose: see the
#                                   build stage; the check below fails the build without it)
#   libtorch1.13                    libtorch.so, libtorch_cpu.so, libc10.so (pulls OpenCV, FFmpeg
#                                   and friends: Debian's LibTorch links them, most of the image)
#   libgrpc++1.51 libgrpc29         gRPC C++ and core (grpc++, grpc++_reflection, grpc, gpr)
#   libprotobuf32 libabsl20220623   protobuf and Abseil
#   libspdlog1.10 libfmt9           logging
#   libprometheus-cpp-core1.0       metrics registry (the HTTP endpoint is rtdiff's own)
#   libssl3                         libcrypto (checkpoint SHA-256)
#   libmujoco2.2.2                  Maze2D physics (rtdiff CLI: dataset generate, analyze)
#   libhdf5-103-1 libhdf5-cpp-103-1 D4RL HDF5 files (rtdiff CLI)
# python3-matplotlib is left out: `rtdiff analyze --plot` then reports that matplotlib is missing.
RUN apt-get update \
 && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends \
      libopenblas0-pthread \
      libtorch1.13 \
      libgrpc++1.51 libgrpc29 libprotobuf32 libabsl20220623 \
      libspdlog1.10 libfmt9 libprometheus-cpp-core1.0 libssl3 \
      libmujoco2.2.2 libhdf5-103-1 libhdf5-cpp-103-1 \
 && rm -rf /var/lib/apt/lists/* \
 # libblas.so.3 is an update-alternatives link; OpenBLAS (priority 100) must win over a reference
 # libblas3 (priority 10) that some dependency might have pulled in. LibTorch takes sgemm_ from it.
 && readlink -f /usr/lib/x86_64-linux-gnu/libblas.so.3 | grep -q openblas-pthread

# A fixed numeric UID/GID, so Kubernetes' runAsNonRoot can verify it and fsGroup can match it.
RUN groupadd --system --gid 10001 rtdiff \
 && useradd --system --uid 10001 --gid rtdiff --home-dir /home/rtdiff --create-home \
      --shell /usr/sbin/nologin rtdiff \
 # /models: where the model repository is mounted (empty here: no model is baked in).
 # /var/cache/rtdiff: the worker's checkpoint cache (pass --cache-dir /var/cache/rtdiff; an
 # emptyDir in Kubernetes).
 && mkdir -p /models /var/cache/rtdiff \
 && chown rtdiff:rtdiff /var/cache/rtdiff

# bin/ and share/ side by side: `rtdiff analyze --plot` looks for <bin>/../share/rtdiff/.
COPY --from=build /src/build/bin/rtdiff /src/build/bin/rtdiff-coordinator \
     /src/build/bin/rtdiff-worker /opt/rtdiff/bin/
COPY --from=build /src/build/share/rtdiff/ /opt/rtdiff/share/rtdiff/
ENV PATH=/opt/rtdiff/bin:$PATH

USER 10001:10001
WORKDIR /home/rtdiff

# Ports used by the Kubernetes manifests (nothing listens unless the flags ask for it):
#   50051 coordinator gRPC (--listen): rtdiff.v1.SynthesisService, WorkerGateway, grpc.health.v1
#   50052 worker grpc.health.v1 (--health-listen)
#   8080  Prometheus metrics, GET /metrics, of either process (--metrics-listen)
EXPOSE 50051 50052 8080

# No ENTRYPOINT, no init: both servers handle SIGTERM themselves as PID 1 (clean shutdown, exit 0)
# and start no child processes to reap. No HEALTHCHECK either: Debian ships no gRPC health client;
# Kubernetes probes gRPC health natively (deploy/k8s).
CMD ["rtdiff", "--help"]
