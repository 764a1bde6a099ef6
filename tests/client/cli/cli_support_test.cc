#include "client/cli/cli_support.h"

#include <gtest/gtest.h>

#include <string>

#include "client/cli/synthesis_flags.h"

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
  // Every synthesis option's flag comes from the options table, once per option named.
  EXPECT_EQ(WithFlagNames("option `dis_m` is too small for option `noise_control`; option `dis_m`"),
            "option `dis_m` is too small for option `noise_control`; option `dis_m` (--dis-m sets "
            "it) (--no-noise-control turns it off)");
  EXPECT_EQ(WithFlagNames("option `no_such_option`"), "option `no_such_option`");
}

TEST(SynthesisOptionFlagsTest, EveryOptionIsAFlagWithItsDefaultAndRangeErrorsNameTheFlag) {
  CLI::App app;
  SynthesisOptions options;
  AddSynthesisOptionFlags(app, &options);
  app.parse(
      "--rewards env --states-per-job 3 --noises-per-state 2 --dis-m 0.25 "
      "--no-noise-control --no-ood --steps 7",
      /*program_name_included=*/false);
  EXPECT_EQ(options.sampling_steps, 7);
  EXPECT_FALSE(options.ood_truncation);
  EXPECT_EQ(options.dis_m, 0.25);
  EXPECT_FALSE(options.noise_control);
  EXPECT_EQ(options.noises_per_state, 2);
  EXPECT_EQ(options.states_per_job, 3);
  EXPECT_EQ(options.rewards, RewardSource::kEnv);
  EXPECT_TRUE(CheckSynthesisOptionFlags(options).ok());

  CLI::App defaults_app;
  SynthesisOptions defaults;
  AddSynthesisOptionFlags(defaults_app, &defaults);
  defaults_app.parse("", /*program_name_included=*/false);
  EXPECT_EQ(SynthesisOptionsKey(defaults), SynthesisOptionsKey(SynthesisOptions()));

  options.dis_m = 0;
  const absl::Status bad = CheckSynthesisOptionFlags(options);
  EXPECT_TRUE(IsUsageError(bad));
  EXPECT_EQ(bad.message(), "--dis-m: must be > 0, got 0");

  CLI::App strict;
  SynthesisOptions unused;
  AddSynthesisOptionFlags(strict, &unused);
  try {
    strict.parse("--rewards simulator", /*program_name_included=*/false);
    ADD_FAILURE() << "--rewards simulator was accepted";
  } catch (const CLI::ParseError& e) {
    EXPECT_NE(std::string(e.what()).find("--rewards"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("valid: model, env"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace rtdiff::cli
