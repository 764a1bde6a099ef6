// The synthesis options as flags of a command: every row of the options table
// (common/synthesis/synthesis_options.h) becomes its flag, with the row's help and default, and
// the table's range check reports as a usage error naming the flag.
//
// Thread-safety: call from the thread that builds and parses the command line.
#ifndef RTDIFF_CLIENT_CLI_SYNTHESIS_FLAGS_H_
#define RTDIFF_CLIENT_CLI_SYNTHESIS_FLAGS_H_

#include <CLI/CLI.hpp>
#include <string>

#include "absl/status/status.h"
#include "absl/strings/string_view.h"
#include "common/synthesis/synthesis_options.h"

namespace rtdiff::cli {

// Adds one flag per option to `command`, parsed into `*options` (which must outlive the
// parse). A bool option's flag sets it to the opposite of its default ("--no-ood"); a
// --rewards value ParseRewardSource does not know is a parse error naming the flag.
void AddSynthesisOptionFlags(CLI::App& command, SynthesisOptions* options);

// The usage error, "<flag>: <problem>", of the first option out of its row's range; OK otherwise.
[[nodiscard]] absl::Status CheckSynthesisOptionFlags(const SynthesisOptions& options);

// How the command line sets the option called `name`: "--no-ood turns it off", "--dis-m sets
// it"; "" when no row has that name.
std::string SynthesisOptionFlagNote(absl::string_view name);

}  // namespace rtdiff::cli

#endif  // RTDIFF_CLIENT_CLI_SYNTHESIS_FLAGS_H_
