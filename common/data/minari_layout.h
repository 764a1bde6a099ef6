// Minari's on-disk layout as rtdiff reads and writes it (common/data/minari_dataset.h): the file
// names and the infos keys, shared by the reader (minari_dataset.cc) and the writer
// (minari_dataset_writer.cc). Internal to rtdiff::hdf5.
#ifndef RTDIFF_COMMON_DATA_MINARI_LAYOUT_H_
#define RTDIFF_COMMON_DATA_MINARI_LAYOUT_H_

#include "common/data/dataset.h"

namespace rtdiff::minari {

inline constexpr char kMetadataFile[] = "metadata.json";  // beside data/
inline constexpr char kMainFile[] = "main_data.hdf5";     // in data/

// The per-step `infos/<name>` arrays an episode may carry and the Dataset field each fills.
struct InfoKey {
  const char* name;
  FloatMatrix Dataset::*matrix;  // nullptr: action_log_probs
};
inline constexpr InfoKey kInfoKeys[] = {{"goal", &Dataset::goals},
                                        {"qpos", &Dataset::qpos},
                                        {"qvel", &Dataset::qvel},
                                        {"action_log_probs", nullptr}};

}  // namespace rtdiff::minari

#endif  // RTDIFF_COMMON_DATA_MINARI_LAYOUT_H_
