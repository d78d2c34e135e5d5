// exo rig info R.rig.json [--json] — bind a rig file to its character and report what it built.
// exo rig info CHAR.exo [--json] — load a compiled rig and report its tables.
// exo rig init CHAR.glb -o CHAR.rig.json [--joints NAMES] [--no-cages] — write an automatic rig.
// exo rig compile R.rig.json|CHAR.glb -o CHAR.exo [--skinning lbs|dqs] — write the compiled runtime rig.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <iomanip>
#include <iostream>
#include <sstream>

#include <nlohmann/json.hpp>

#include "character_args.h"
#include "commands.h"
#include "number_checks.h"
#include "exo/core/offline/error.h"
#include "exo/core/parallel.h"
#include "exo/rig/offline/rig_asset_write.h"
#include "exo/rig/offline/rig_file.h"

namespace exo::cli {

namespace {

std::string Bytes(std::size_t b) {
  std::ostringstream s;
  if (b < 10 * 1024) s << b << " B";
  else if (b < 10 * 1024 * 1024) s << std::fixed << std::setprecision(1) << static_cast<double>(b) / 1024.0 << " KiB";
  else s << std::fixed << std::setprecision(1) << static_cast<double>(b) / (1024.0 * 1024.0) << " MiB";
  return s.str();
}

// "1 layer", "2 layers" ("1 vertex", "2 vertices" with the plural given).
std::string Count(std::size_t n, const std::string& noun, const std::string& plural = "") {
  return std::to_string(n) + " " + (n == 1 ? noun : plural.empty() ? noun + "s" : plural);
}

// A layer's bound table for `exo rig info`: its layout, bytes and, for a compressed cage, its
// regions' ranks (rank −1: a region kept exact).
struct TableInfo {
  std::string layout;  ///< "ffd", "dense", "csr", "compressed" or "polyline"
  std::size_t bytes = 0;
  std::size_t regions = 0, exact_regions = 0;
  int max_rank = 0;
  double mean_rank = 0;  ///< over the low-rank regions
};
TableInfo LayerTable(const rig::RigLayer& l) {
  TableInfo t;
  t.bytes = l.table_bytes();
  if (l.ffd) {
    t.layout = "ffd";
  } else if (l.cage) {
    const core::CageTable& c = *l.cage;
    t.layout = c.compressed() ? "compressed" : c.dense ? "dense" : "csr";
    if (c.compressed()) {
      t.regions = c.region_rank.size();
      std::size_t low = 0;
      for (const std::int32_t r : c.region_rank) {
        if (r < 0) {
          ++t.exact_regions;
          continue;
        }
        t.max_rank = std::max(t.max_rank, static_cast<int>(r));
        t.mean_rank += r;
        ++low;
      }
      if (low) t.mean_rank /= static_cast<double>(low);
    }
  } else if (l.polyline) {
    t.layout = "polyline";
  }
  return t;
}
nlohmann::ordered_json ToJson(const TableInfo& t) {
  nlohmann::ordered_json j = {{"layout", t.layout}, {"bytes", t.bytes}};
  if (t.layout == "compressed") {
    j["regions"] = t.regions;
    j["exact_regions"] = t.exact_regions;
    j["max_rank"] = t.max_rank;
    j["mean_rank"] = t.mean_rank;
  }
  return j;
}
std::string ToText(const TableInfo& t) {
  std::ostringstream s;
  s << t.layout << " table " << Bytes(t.bytes);
  if (t.layout == "compressed") {
    s << " (" << Count(t.regions, "region") << ", " << t.exact_regions << " exact, rank ≤ " << t.max_rank << ")";
  }
  return s.str();
}

// `exo rig info CHAR.exo`: what the compiled rig holds.
int CompiledRigInfo(const std::string& file, bool json) {
  const auto start = std::chrono::steady_clock::now();
  const rig::RigAsset a = rig::ReadRigAssetFile(file);
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  const rig::Rig& r = a.rig;
  std::size_t tables = 0;
  for (const rig::RigLayer& l : r.layers) tables += LayerTable(l).bytes;
  const std::size_t file_bytes = std::filesystem::file_size(file);
  if (json) {
    nlohmann::ordered_json j;
    j["file"] = file;
    j["format_version"] = rig::kRigAssetVersion;
    j["file_bytes"] = file_bytes;
    j["joints"] = r.skeleton.joint_count();
    j["vertices"] = r.vertex_count;
    j["triangles"] = r.triangles.size() / 3;
    j["skinning"] = rig::ToString(r.skinning);
    j["control_points"] = r.point_count();
    j["drivers"] = r.drivers.size();
    j["muscles"] = r.muscles.size();
    j["contacts"] = r.contacts.size();
    j["blended"] = r.blend.vertices.size();
    j["rig_bytes"] = r.bytes();
    j["load_seconds"] = seconds;
    nlohmann::ordered_json layers = nlohmann::ordered_json::array();
    for (std::size_t i = 0; i < r.layers.size(); ++i) {
      const rig::RigLayer& l = r.layers[i];
      layers.push_back({{"index", i},
                        {"name", l.name},
                        {"kind", rig::ToString(l.kind)},
                        {"control_points", l.point_end - l.point_begin},
                        {"table", ToJson(LayerTable(l))}});
    }
    j["layers"] = layers;
    nlohmann::ordered_json anims = nlohmann::ordered_json::array();
    for (const rig::Animation& an : a.animations) anims.push_back({{"name", an.name}, {"duration", an.duration}, {"channels", an.channels.size()}});
    j["animations"] = anims;
    std::cout << j.dump(2) << "\n";
    return 0;
  }
  std::cout << file << ": compiled rig, format version " << rig::kRigAssetVersion << ", " << Bytes(file_bytes) << ", loaded in "
            << std::fixed << std::setprecision(2) << seconds * 1e3 << " ms\n";
  std::cout.unsetf(std::ios::floatfield);
  std::cout << "skeleton: " << Count(r.skeleton.joint_count(), "joint") << "; skin: " << Count(r.vertex_count, "vertex", "vertices")
            << ", " << Count(r.triangles.size() / 3, "triangle") << ", skinning " << rig::ToString(r.skinning) << "\n";
  std::cout << "layers: " << r.layers.size() << ", " << Count(r.point_count(), "control point") << ", " << Count(r.drivers.size(), "driver")
            << ", " << Count(r.muscles.size(), "muscle") << ", " << Count(r.contacts.size(), "contact") << "\n";
  for (std::size_t i = 0; i < r.layers.size(); ++i) {
    const rig::RigLayer& l = r.layers[i];
    std::cout << "  [" << i << "] " << l.name << "  " << rig::ToString(l.kind) << "  " << l.point_end - l.point_begin << " points, "
              << ToText(LayerTable(l)) << "\n";
  }
  std::cout << "animations: " << a.animations.size();
  for (std::size_t i = 0; i < a.animations.size(); ++i) std::cout << (i ? ", " : " (") << '"' << a.animations[i].name << '"';
  std::cout << (a.animations.empty() ? "" : ")") << "\n";
  std::cout << "memory: " << Bytes(tables) << " of bound tables, " << Bytes(r.bytes()) << " for the whole rig\n";
  return 0;
}

void AddRigInfo(CLI::App& rig, int* exit_code) {
  struct Options {
    std::string file;
    bool json = false, allow_changed = false;
    int threads = 0;
  };
  auto opt = std::make_shared<Options>();
  CLI::App* cmd = rig.add_subcommand("info", "Bind a rig file to its character and report its layers, control points, "
                                             "vertices reached, memory and bind time");
  cmd->add_option("file", opt->file, "rig file (NAME.rig.json) or compiled rig (NAME.exo)")->required();
  cmd->add_flag("--json", opt->json, "print one JSON object on stdout");
  cmd->add_flag("--allow-changed-character", opt->allow_changed, "bind even when the character's SHA-256 differs from the rig file's");
  cmd->add_option("--threads", opt->threads, "worker threads (0: all cores)")->check(ThreadCount());
  cmd->callback([opt, exit_code] {
    *exit_code = RunGuarded([&] {
      if (IsCompiledRig(opt->file)) return CompiledRigInfo(opt->file, opt->json);
      core::ThreadPool pool(opt->threads);
      rig::RigFileOptions options;
      options.allow_changed_character = opt->allow_changed;
      const rig::LoadedRig r = rig::LoadRigFile(opt->file, options, pool);
      PrintWarnings(r.warnings);
      const rig::RigBuildSummary& s = r.summary;
      std::size_t points = 0, tables = 0;
      for (const auto& l : s.layers) {
        points += l.control_points;
        tables += l.table_bytes;
      }
      if (opt->json) {
        nlohmann::ordered_json j;
        j["file"] = opt->file;
        j["character"] = r.character.file.generic_string();
        j["character_sha256"] = r.definition.character_sha256;
        j["skinning"] = rig::ToString(r.definition.skinning);
        j["vertices"] = s.vertices;
        j["skin_only"] = s.skin_only;
        j["blended"] = s.blended;
        j["control_points"] = points;
        j["table_bytes"] = tables;
        j["rig_bytes"] = s.bytes;
        j["bind_seconds"] = s.seconds;
        nlohmann::ordered_json layers = nlohmann::ordered_json::array();
        std::size_t bound = 0;
        for (std::size_t i = 0; i < r.definition.layers.size(); ++i) {
          const rig::LayerDef& d = r.definition.layers[i];
          nlohmann::ordered_json l;
          l["index"] = i;
          if (!d.enabled) {
            l["name"] = d.name;
            l["kind"] = rig::ToString(d.kind);
            l["enabled"] = false;
          } else {
            const rig::RigLayerSummary& ls = s.layers[bound++];
            l["name"] = ls.name;
            l["kind"] = ls.kind;
            l["enabled"] = true;
            l["control_points"] = ls.control_points;
            l["vertices"] = ls.vertices;
            l["vertices_full"] = ls.vertices_full;
            l["table_bytes"] = ls.table_bytes;
            l["table"] = ToJson(LayerTable(r.rig.layers[bound - 1]));
            l["bind_seconds"] = ls.bind_seconds;
          }
          layers.push_back(l);
        }
        j["layers"] = layers;
        std::cout << j.dump(2) << "\n";
        return 0;
      }
      std::cout << opt->file << ": " << r.character.file.string() << " (" << s.vertices << " vertices), skinning "
                << rig::ToString(r.definition.skinning) << "\n";
      std::cout << "layers: " << r.definition.layers.size() << " (" << s.layers.size() << " bound), " << points
                << (points == 1 ? " control point\n" : " control points\n");
      std::size_t bound = 0;
      for (std::size_t i = 0; i < r.definition.layers.size(); ++i) {
        const rig::LayerDef& d = r.definition.layers[i];
        if (!d.enabled) {
          std::cout << "  [" << i << "] " << d.name << "  " << rig::ToString(d.kind) << "  disabled\n";
          continue;
        }
        const rig::RigLayerSummary& ls = s.layers[bound++];
        std::cout << "  [" << i << "] " << ls.name << "  " << ls.kind << "  " << ls.control_points << " points, "
                  << ls.vertices << " vertices (" << ls.vertices_full << " fully), " << ToText(LayerTable(r.rig.layers[bound - 1]))
                  << ", bound in " << std::fixed << std::setprecision(1) << ls.bind_seconds * 1e3 << " ms\n";
        std::cout.unsetf(std::ios::floatfield);
      }
      std::cout << "vertices: " << s.vertices - s.skin_only << " reached by layers, " << s.skin_only << " skin only, "
                << s.blended << " blended\n";
      std::cout << "memory: " << Bytes(tables) << " of bound tables, " << Bytes(s.bytes) << " for the whole rig\n";
      std::cout << "bind time: " << std::fixed << std::setprecision(1) << s.seconds * 1e3 << " ms\n";
      return 0;
    });
  });
}

void AddRigInit(CLI::App& rig, int* exit_code) {
  struct Options {
    std::string file, out, joints;
    bool no_cages = false;
    int threads = 0;
  };
  auto opt = std::make_shared<Options>();
  CLI::App* cmd = rig.add_subcommand("init", "Write an automatic rig of a character: joint lattices, bone lattices on long bones, "
                                             "polylines on chains of short bones, cages where a joint has several skinned children");
  cmd->add_option("file", opt->file, "glTF file (.gltf or .glb)")->required();
  cmd->add_option("-o,--output", opt->out, "rig file to write (NAME.rig.json), atomically")->required();
  cmd->add_option("--joints", opt->joints, "only these joints get layers (comma-separated glTF node names)");
  cmd->add_flag("--no-cages", opt->no_cages, "build no cages (only lattices and polylines)");
  cmd->add_option("--threads", opt->threads, "worker threads (0: all cores)")->check(ThreadCount());
  cmd->callback([opt, exit_code] {
    *exit_code = RunGuarded([&] {
      core::ThreadPool pool(opt->threads);
      const rig::LoadedCharacter character = rig::LoadGltf(opt->file);
      PrintWarnings(character.warnings);
      rig::RigInitOptions options;
      options.cages = !opt->no_cages;
      std::stringstream names(opt->joints);
      for (std::string name; std::getline(names, name, ',');)
        if (!name.empty()) options.joints.push_back(name);
      std::vector<std::string> report;
      rig::RigDefinition def = rig::InitRig(character.scene, options, &report, pool);
      const std::filesystem::path out = std::filesystem::absolute(opt->out);
      def.character = std::filesystem::absolute(opt->file).lexically_relative(out.parent_path());
      def.character_sha256 = rig::Sha256FileHex(opt->file);
      rig::WriteRigFile(out, def);
      for (const auto& line : report) std::cout << "  " << line << "\n";
      std::cout << opt->out << ": " << Count(def.layers.size(), "layer") << " for " << opt->file << "\n";
      return 0;
    });
  });
}

void AddRigCompile(CLI::App& rig, int* exit_code) {
  struct Options {
    std::string file, out, skinning = "lbs";
    bool allow_changed = false;
    int threads = 0;
  };
  auto opt = std::make_shared<Options>();
  CLI::App* cmd = rig.add_subcommand("compile", "Write the compiled runtime rig (NAME.exo, docs/asset.md) of a rig file, or of a "
                                                "character with no rig (skeleton, skin, animations)");
  cmd->add_option("file", opt->file, "rig file (NAME.rig.json), or glTF file (.gltf or .glb)")->required();
  cmd->add_option("-o,--output", opt->out, "compiled rig to write (NAME.exo), atomically")->required();
  CLI::Option* skinning = cmd->add_option("--skinning", opt->skinning, "for a glTF: lbs or dqs")->check(CLI::IsMember({"lbs", "dqs"}));
  cmd->add_flag("--allow-changed-character", opt->allow_changed, "bind even when the character's SHA-256 differs from the rig file's");
  cmd->add_option("--threads", opt->threads, "worker threads (0: all cores)")->check(ThreadCount());
  cmd->callback([opt, skinning, exit_code] {
    *exit_code = RunGuarded([&] {
      core::ThreadPool pool(opt->threads);
      const std::string ext = std::filesystem::path(opt->file).extension().string();
      rig::RigAsset asset;
      if (ext == ".gltf" || ext == ".glb") {
        const rig::LoadedCharacter character = rig::LoadGltf(opt->file);
        PrintWarnings(character.warnings);
        rig::RigDefinition def;
        def.source = opt->file;
        def.skinning = opt->skinning == "dqs" ? rig::SkinningMethod::kDualQuaternion : rig::SkinningMethod::kLinear;
        asset = rig::MakeRigAsset(character.scene, rig::BuildRig(character.scene, def, rig::RigBuildOptions{}, pool));
      } else {
        if (skinning->count() > 0) throw core::InputError(opt->file + ": --skinning is the rig file's own (\"skinning\") for a rig file");
        rig::RigFileOptions options;
        options.allow_changed_character = opt->allow_changed;
        rig::LoadedRig loaded = rig::LoadRigFile(opt->file, options, pool);
        PrintWarnings(loaded.warnings);
        asset = rig::MakeRigAsset(loaded.character.scene, std::move(loaded.rig));
      }
      rig::WriteRigAsset(opt->out, asset);
      std::cout << opt->out << ": " << Count(asset.rig.skeleton.joint_count(), "joint") << ", " << Count(asset.rig.vertex_count, "vertex", "vertices")
                << ", " << Count(asset.rig.layers.size(), "layer") << ", " << Count(asset.animations.size(), "animation") << ", "
                << Bytes(std::filesystem::file_size(opt->out)) << "\n";
      return 0;
    });
  });
}

}  // namespace

bool IsCompiledRig(const std::string& file) { return std::filesystem::path(file).extension() == ".exo"; }

void AddRigCommand(CLI::App& app, int* exit_code) {
  CLI::App* rig = app.add_subcommand("rig", "Rig files (NAME.rig.json, docs/rig.md)");
  rig->require_subcommand(1);
  AddRigInfo(*rig, exit_code);
  AddRigInit(*rig, exit_code);
  AddRigCompile(*rig, exit_code);
}

}  // namespace exo::cli
