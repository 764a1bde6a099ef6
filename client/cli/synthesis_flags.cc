#include "client/cli/synthesis_flags.h"

#include <cstdint>

#include "absl/status/statusor.h"
#include "absl/strings/str_cat.h"
#include "client/cli/cli_support.h"

namespace rtdiff::cli {
namespace {

struct AddFlags {
  CLI::App& command;

  template <typename T>
  void operator()(const NumberOption<T>& row, T& value) {
    CLI::Option* flag = command.add_option(row.flag, value, row.help);
    // 0 means "the checkpoint's default" for such a row: no default is shown for it.
    if (!row.zero_is_default) flag->default_val(row.default_value);
  }
  void operator()(const SwitchOption& row, bool& value) {
    command.add_flag_callback(
        row.flag, [&value, &row] { value = !row.default_value; }, row.help);
  }
  void operator()(const RewardSourceOption& row, RewardSource& value) {
    command
        .add_option_function<std::string>(
            row.flag,
            [&value, &row](const std::string& name) {
              const absl::StatusOr<RewardSource> source = ParseRewardSource(name);
              if (!source.ok()) {
                throw CLI::ValidationError(row.flag, std::string(source.status().message()));
              }
              value = *source;
            },
            row.help)
        ->default_str(RewardSourceName(row.default_value));
  }
};

struct FlagNote {
  absl::string_view name;
  std::string note;

  template <typename Row, typename T>
  void operator()(const Row& row, const T&) {
    if (name == row.name) note = absl::StrCat(row.flag, " sets it");
  }
  void operator()(const SwitchOption& row, const bool&) {
    if (name == row.name) {
      note = absl::StrCat(row.flag, row.default_value ? " turns it off" : " turns it on");
    }
  }
};

}  // namespace

void AddSynthesisOptionFlags(CLI::App& command, SynthesisOptions* options) {
  VisitSynthesisOptions(*options, AddFlags{command});
}

absl::Status CheckSynthesisOptionFlags(const SynthesisOptions& options) {
  const std::optional<InvalidSynthesisOption> invalid = FindInvalidSynthesisOption(options);
  if (!invalid.has_value()) return absl::OkStatus();
  return UsageError(invalid->flag, invalid->problem);
}

std::string SynthesisOptionFlagNote(absl::string_view name) {
  const SynthesisOptions defaults;
  FlagNote note{name, ""};
  VisitSynthesisOptions(defaults, note);
  return note.note;
}

}  // namespace rtdiff::cli
