// ReadD4rlFile on well-formed HDF5 files of any shape, type and content: each input describes a
// file (which D4RL keys exist, as what HDF5 type, rank and shape, holding which values, and a
// read budget); the target writes it with libhdf5 and reads it back. Every outcome must be a
// dataset that passes ValidateDataset, or an INVALID_ARGUMENT / RESOURCE_EXHAUSTED whose message
// starts with the path; anything else (a crash, an allocation past the budget, another code)
// fails. Declared shapes go up to 2^40 rows through chunked, never-written arrays, so the budget
// is exercised without writing gigabytes.
//
// Not covered: libhdf5's own parsing of corrupt files (d4rl_hdf5.h: read only files you trust).
#include <H5Cpp.h>
#include <fuzzer/FuzzedDataProvider.h>
#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "common/data/d4rl_hdf5.h"
#include "common/data/dataset.h"

namespace {

const char* const kKeys[] = {
    "observations",      "actions",    "rewards",    "terminals",  "timeouts",
    "next_observations", "infos/goal", "infos/qpos", "infos/qvel", "infos"};

H5::DataType FileType(int choice) {
  switch (choice) {
    case 0:
      return H5::PredType::NATIVE_FLOAT;
    case 1:
      return H5::PredType::NATIVE_DOUBLE;
    case 2:
      return H5::PredType::NATIVE_INT32;
    case 3:
      return H5::PredType::NATIVE_UINT8;
    case 4: {
      H5::EnumType bools(H5::PredType::NATIVE_INT8);
      int8_t v = 0;
      bools.insert("FALSE", &v);
      v = 1;
      bools.insert("TRUE", &v);
      return bools;
    }
    default:
      return H5::StrType(H5::PredType::C_S1, 4);
  }
}

void WriteKey(H5::H5File& file, const std::string& key, FuzzedDataProvider& in) {
  if (key == "infos") {
    if (in.ConsumeBool()) file.createGroup("infos");
    return;
  }
  if (key.rfind("infos/", 0) == 0 && !file.nameExists("infos")) file.createGroup("infos");
  if (in.ConsumeIntegralInRange(0, 9) == 0) {  // a group where a dataset belongs
    file.createGroup(key);
    return;
  }
  const int type_choice = in.ConsumeIntegralInRange(0, 5);
  const H5::DataType type = FileType(type_choice);
  const int rank = in.ConsumeIntegralInRange(0, 3);
  const bool huge = in.ConsumeIntegralInRange(0, 7) == 0;
  std::vector<hsize_t> dims(static_cast<size_t>(rank));
  hsize_t elements = 1;
  for (int i = 0; i < rank; ++i) {
    dims[i] = huge && i == 0 ? hsize_t{1} << in.ConsumeIntegralInRange(20, 40)
                             : in.ConsumeIntegralInRange<hsize_t>(0, 6);
    elements *= dims[i];
  }
  const H5::DataSpace space =
      rank == 0 ? H5::DataSpace(H5S_SCALAR) : H5::DataSpace(rank, dims.data());
  if (huge && elements > 0) {  // chunked and never written: reads as fill values
    std::vector<hsize_t> chunk(dims.size());
    for (size_t i = 0; i < dims.size(); ++i) chunk[i] = std::min<hsize_t>(dims[i], 1024);
    H5::DSetCreatPropList props;
    props.setChunk(rank, chunk.data());
    props.setDeflate(1);
    file.createDataSet(key, type, space, props);
    return;
  }
  H5::DataSet ds = file.createDataSet(key, type, space);
  if (elements == 0 || type_choice == 5) return;
  if (type_choice == 4) {
    std::vector<int8_t> flags(elements);
    for (auto& f : flags) f = static_cast<int8_t>(in.ConsumeIntegralInRange(0, 1));
    ds.write(flags.data(), type);
    return;
  }
  std::vector<double> values(elements);
  for (auto& v : values) {
    switch (in.ConsumeIntegralInRange(0, 7)) {
      case 0:
        v = std::numeric_limits<double>::quiet_NaN();
        break;
      case 1:
        v = std::numeric_limits<double>::infinity();
        break;
      case 2:
        v = 1e300;
        break;
      case 3:
        v = 2;
        break;
      default:
        v = in.ConsumeIntegralInRange(0, 1);
    }
  }
  ds.write(values.data(), H5::PredType::NATIVE_DOUBLE);
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const std::string path = "/tmp/rtdiff_fuzz_d4rl." + std::to_string(::getpid()) + ".h5";
  FuzzedDataProvider in(data, size);
  H5::Exception::dontPrint();
  try {
    H5::H5File file(path, H5F_ACC_TRUNC);
    for (const char* key : kKeys) {
      if (in.ConsumeIntegralInRange(0, 3) != 0) WriteKey(file, key, in);
    }
    file.close();
  } catch (const H5::Exception&) {
    return 0;  // a description libhdf5 cannot write (e.g. a key below a dataset): not a read case
  }
  // The largest budget stays well under the fuzzer's RSS limit (scripts/fuzz.sh: 2 GiB): an
  // array the budget admits is allocated, so the default (8 GiB) would stop the fuzzer with an
  // out-of-memory on a legal file instead of testing anything.
  const int64_t budgets[] = {64, 4096, int64_t{256} << 20};
  const int64_t budget = budgets[in.ConsumeIntegralInRange(0, 2)];
  const absl::StatusOr<rtdiff::Dataset> read = rtdiff::ReadD4rlFile(path, budget);
  if (read.ok()) {
    if (!rtdiff::ValidateDataset(*read, path).ok()) std::abort();
  } else {
    const absl::StatusCode code = read.status().code();
    if (code != absl::StatusCode::kInvalidArgument &&
        code != absl::StatusCode::kResourceExhausted) {
      std::fprintf(stderr, "unexpected code: %s\n", read.status().ToString().c_str());
      std::abort();
    }
    if (read.status().message().rfind(path, 0) != 0) std::abort();
  }
  std::remove(path.c_str());
  return 0;
}
