# Unit tests of the engine, one folder per layer of common/ (lowest first).
foreach(layer base runtime data env model diffusion checkpoint ood synthesis analysis rpc)
  add_subdirectory(${layer})
endforeach()
