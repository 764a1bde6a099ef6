#include "client/cli/cli_support.h"

#include <gtest/gtest.h>

namespace rtdiff::cli {
namespace {

TEST(WithFlagNamesTest, EngineOptionsGainTheFlagThatSetsThem) {
  // Engine layers name their options; the command line adds the flag for each one named.
  EXPECT_EQ(WithFlagNames("x/1: already exists; set option `overwrite` to replace it"),
            "x/1: already exists; set option `overwrite` to replace it (--overwrite sets it)");
  EXPECT_EQ(WithFlagNames("model m has no OOD detector (ood_detector.bin), but option "
                          "`ood_truncation` is on"),
            "model m has no OOD detector (ood_detector.bin), but option `ood_truncation` is on "
            "(--no-ood turns it off)");
  EXPECT_EQ(WithFlagNames("no option named here"), "no option named here");
}

}  // namespace
}  // namespace rtdiff::cli
