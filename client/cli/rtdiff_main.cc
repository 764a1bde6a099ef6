// rtdiff: the command-line tool (dataset generation and inspection, environment scoring, …).
#include <CLI/CLI.hpp>

#include "client/cli/agent_commands.h"
#include "client/cli/analyze_command.h"
#include "client/cli/bench_commands.h"
#include "client/cli/cli_support.h"
#include "client/cli/dataset_commands.h"
#include "client/cli/env_commands.h"
#include "client/cli/illustrate_command.h"
#include "client/cli/model_commands.h"
#include "client/cli/synthesize_command.h"
#include "client/cli/train_command.h"

int main(int argc, char** argv) {
  CLI::App app{"rtdiff: reverse trajectory synthesis via diffusion for offline RL"};
  app.require_subcommand(1);
  int exit_code = rtdiff::cli::kExitOk;
  rtdiff::cli::RegisterDatasetCommands(app, &exit_code);
  rtdiff::cli::RegisterEnvCommands(app, &exit_code);
  rtdiff::cli::RegisterTrainCommand(app, &exit_code);
  rtdiff::cli::RegisterModelCommands(app, &exit_code);
  rtdiff::cli::RegisterSynthesizeCommand(app, &exit_code);
  rtdiff::cli::RegisterAnalyzeCommand(app, &exit_code);
  rtdiff::cli::RegisterAgentCommands(app, &exit_code);
  rtdiff::cli::RegisterBenchCommands(app, &exit_code);
  rtdiff::cli::RegisterIllustrateCommands(app, &exit_code);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int code = app.exit(e);
    return code == 0 ? rtdiff::cli::kExitOk : rtdiff::cli::kExitUsage;
  }
  return exit_code;
}
