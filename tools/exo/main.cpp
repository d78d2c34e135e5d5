// exo — the exoskin command line. Thin subcommands over the libraries; see `exo --help`.
#include <cstdio>
#include <iostream>

#include "commands.h"
#include "exo/core/offline/error.h"
#include "exo/core/version.h"

namespace exo::cli {

int RunGuarded(const std::function<int()>& body) {
  try {
    return body();
  } catch (const exo::core::InputError& e) {
    std::cerr << "exo: error: " << e.what() << "\n";
    return 2;
  } catch (const std::bad_alloc&) {
    std::cerr << "exo: error: out of memory\n";
    return 2;
  } catch (const std::exception& e) {
    std::cerr << "exo: internal error: " << e.what() << "\n";
    return 1;
  }
}

}  // namespace exo::cli

int main(int argc, char** argv) {
  CLI::App app{"exoskin: skeleton → lattices → skin. Deform, pose, bake and benchmark characters.", "exo"};
  app.set_version_flag("--version", std::string("exo ") + exo::kVersion);
  app.require_subcommand(1);
  app.option_defaults()->always_capture_default();  // --help shows each option's default
  int exit_code = 0;
  exo::cli::AddDeformCommand(app, &exit_code);
  exo::cli::AddBenchCommand(app, &exit_code);
  exo::cli::AddInfoCommand(app, &exit_code);
  exo::cli::AddPoseCommand(app, &exit_code);
  exo::cli::AddBakeCommand(app, &exit_code);
  exo::cli::AddRigCommand(app, &exit_code);
  exo::cli::AddQualityCommand(app, &exit_code);
  exo::cli::AddFitCommand(app, &exit_code);
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForVersion& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    app.exit(e);  // prints the message and usage
    return 2;
  }
  return exit_code;
}
