// exo deform --spec SPEC.json IN.obj OUT.obj — runs a deformer stack on an OBJ mesh.
#include <chrono>
#include <iostream>

#include "commands.h"
#include "number_checks.h"
#include "exo/core/offline/atomic_file.h"
#include "exo/core/offline/deformer.h"
#include "exo/core/offline/obj.h"

namespace exo::cli {

void AddDeformCommand(CLI::App& app, int* exit_code) {
  struct Options {
    std::string spec, in, out, report;
    int threads = 0;
  };
  auto opt = std::make_shared<Options>();
  CLI::App* cmd = app.add_subcommand("deform", "Deform an OBJ mesh with the deformers of a JSON spec (docs/deform-spec.md)");
  cmd->add_option("--spec", opt->spec, "deformer spec (JSON)")->required();
  cmd->add_option("input", opt->in, "input mesh (.obj)")->required();
  cmd->add_option("output", opt->out, "output mesh (.obj), written atomically")->required();
  cmd->add_option("--threads", opt->threads, "worker threads (0: all cores)")->check(ThreadCount());
  cmd->add_option("--report", opt->report, "write a JSON report of timings and statistics ('-' for stdout)");
  cmd->callback([opt, exit_code] {
    *exit_code = RunGuarded([&] {
      const auto t0 = std::chrono::steady_clock::now();
      core::DeformStack stack = core::LoadDeformStack(opt->spec);
      const core::ObjMesh mesh = core::ReadObj(opt->in);
      core::ThreadPool pool(opt->threads);
      nlohmann::json report;
      const core::Mesh out = stack.Run(mesh, pool, opt->report.empty() ? nullptr : &report);
      core::WriteObj(core::WithObjAttributes(out, mesh), std::filesystem::path(opt->out));
      if (!opt->report.empty()) {
        report["input"] = opt->in;
        report["output"] = opt->out;
        report["spec"] = opt->spec;
        report["total_seconds"] =
            std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        const std::string text = report.dump(2) + "\n";
        if (opt->report == "-") std::cout << text;
        else core::WriteFileAtomically(opt->report, text);
      }
      return 0;
    });
  });
}

}  // namespace exo::cli
