#include "common/ood/length_control.h"

namespace rtdiff {

int TruncatedLength(const std::vector<double>& distances_s0_to_sL, double dis_m) {
  const int length = static_cast<int>(distances_s0_to_sL.size()) - 1;  // L
  for (int i = 1; i <= length; ++i) {
    // `!(d <= dis_m)` rather than `d > dis_m`, so that NaN cuts too.
    if (!(distances_s0_to_sL[i] <= dis_m)) return i - 1;
  }
  return length < 0 ? 0 : length;
}

}  // namespace rtdiff
