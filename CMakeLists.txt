cmake_minimum_required(VERSION 3.25)
project(rtdiff VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE RelWithDebInfo CACHE STRING "Build type" FORCE)
endif()

set(RTDIFF_SANITIZE "" CACHE STRING "Sanitizer: address, undefined, thread or empty")
set_property(CACHE RTDIFF_SANITIZE PROPERTY STRINGS "" address undefined thread)
option(RTDIFF_BUILD_TESTS "Build the GoogleTest suite" ON)

find_program(RTDIFF_CCACHE ccache)
if(RTDIFF_CCACHE)
  set(CMAKE_CXX_COMPILER_LAUNCHER ${RTDIFF_CCACHE})
  set(CMAKE_C_COMPILER_LAUNCHER ${RTDIFF_CCACHE})
endif()

include(cmake/rtdiff.cmake)

find_package(absl REQUIRED)
find_package(spdlog REQUIRED)
find_package(Eigen3 REQUIRED NO_MODULE)
find_package(mujoco REQUIRED)
find_package(HDF5 REQUIRED COMPONENTS C CXX)
find_package(CLI11 REQUIRED)
find_package(nlohmann_json REQUIRED)
find_package(Threads REQUIRED)
find_package(Torch REQUIRED)
find_package(Protobuf REQUIRED)
find_package(gRPC CONFIG REQUIRED)
find_package(OpenSSL REQUIRED)
find_package(prometheus-cpp CONFIG REQUIRED)
if(RTDIFF_BUILD_TESTS)
  find_package(GTest REQUIRED)
endif()

# Lowest layer first (docs/architecture.md); scripts/check_layers.py keeps includes in this order.
add_subdirectory(proto)
add_subdirectory(common)
add_subdirectory(client)      # client/lib, client/rl
add_subdirectory(bench)       # measurement tools on the engine and the client library
add_subdirectory(client/cli)  # the `rtdiff` command line, on top of all of it
add_subdirectory(server)
add_subdirectory(worker)

if(RTDIFF_BUILD_TESTS)
  include(GoogleTest)
  enable_testing()
  add_subdirectory(tests)
endif()
