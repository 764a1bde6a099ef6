# The engine, one folder per layer, lowest first (docs/architecture.md); a folder's code includes
# only its own folder and the folders above it in this list (scripts/check_layers.py checks).
# No gRPC below rpc/.
add_subdirectory(base)
add_subdirectory(runtime)
add_subdirectory(data)
add_subdirectory(env)
add_subdirectory(model)
add_subdirectory(diffusion)
add_subdirectory(checkpoint)
add_subdirectory(ood)
add_subdirectory(synthesis)
add_subdirectory(analysis)
add_subdirectory(rpc)
