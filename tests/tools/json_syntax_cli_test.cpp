// Every JSON format exoskin reads reports a syntax error the same way, through core::ParseSpecText:
// `FILE:LINE:COLUMN: invalid JSON: what is wrong`, in the project's words and printable ASCII,
// exit status 2 and nothing written: deformer specs (`exo deform`), rig files (`exo pose --rig`),
// fit targets (`exo fit --targets`), glTF JSON (`exo info`, a .gltf and a GLB's JSON chunk).
#include <gtest/gtest.h>

#include <string>

#include "test_util.h"

namespace exo::test {
namespace {

namespace fs = std::filesystem;

struct Case {
  std::string text;      // the damaged file
  std::string expected;  // what follows "FILE:"
};

// Runs `command` (which names `file`, written with the case's text): exit 2, the expected message
// after the file's name, printable, under 200 characters without the folder's path, no output.
void Check(const fs::path& dir, const fs::path& file, const std::string& command, const Case& c, const fs::path& output) {
  SCOPED_TRACE(file.filename().string() + ": " + c.expected);
  WriteText(file, c.text);
  fs::remove(output);
  const auto r = Exo(command);
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find(file.string() + ":" + c.expected + "\n"), std::string::npos) << r.output;
  for (const char ch : r.output)
    EXPECT_TRUE(ch == '\n' || (static_cast<unsigned char>(ch) >= 0x20 && static_cast<unsigned char>(ch) <= 0x7E)) << r.output;
  std::string text = r.output;
  for (std::size_t at; (at = text.find(dir.string())) != std::string::npos;) text.erase(at, dir.string().size());
  EXPECT_LT(text.size(), 200u) << r.output;
  EXPECT_FALSE(fs::exists(output)) << "a refused command wrote " << output;
}

TEST(JsonSyntaxCli, EverySpecFormatReportsSyntaxErrorsInOneStyle) {
  const fs::path dir = TempDir("json_syntax_cli");
  const fs::path arm = GltfAsset("arm.glb");
  const fs::path obj = dir / "out.obj";

  // A deformer spec.
  WriteText(dir / "in.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n");
  const fs::path spec = dir / "spec.json";
  const std::string deform = "deform --spec " + ShellQuote(spec) + " " + ShellQuote(dir / "in.obj") + " " + ShellQuote(obj);
  for (const Case& c : {Case{"{\"deformers\": [{\"type\": \"twist\"\n  \"rate\": 1}]}", "2:3: invalid JSON: expected ',' or '}' after an object member, got '\"'"},
                        Case{"{\"deformers\": [{\"type\": \"twist\", \"rate\": NaN}]}", "1:42: invalid JSON: 'NaN' is not JSON (JSON has no NaN or infinity)"},
                        Case{"{\"deformers\": [{\"type\": \"twist\", \"rate\": 1e400}]}", "1:42: invalid JSON: number '1e400' is beyond the range of a double"},
                        Case{"{\"deformers\": [{\"type\": \"tw\xC3ist\"}]}", "1:28: invalid JSON: invalid UTF-8 byte 0xC3 in a string"}})
    Check(dir, spec, deform, c, obj);

  // A rig file.
  const fs::path rig = dir / "arm.rig.json";
  const std::string pose = "pose " + ShellQuote(arm) + " --rig " + ShellQuote(rig) + " -o " + ShellQuote(obj);
  for (const Case& c : {Case{"{\"version\": 1,\n \"layers\": [\n  {\"name\": \"elbow\", }\n ]}", "3:21: invalid JSON: trailing comma before '}' (expected another object member)"},
                        Case{"{\"version\": 1, \"name\": \"arm", "1:24: invalid JSON: unterminated string (no closing quote before the end of the text)"},
                        Case{"{\"version\": 1, \"layers\": [\x1b[31m]}", "1:27: invalid JSON: expected a value, got control character 0x1B"}})
    Check(dir, rig, pose, c, obj);

  // Fit targets (the rig and character are good: the targets are what is read wrong).
  ASSERT_EQ(Exo("rig init " + ShellQuote(arm) + " -o " + ShellQuote(rig)).exit_code, 0);
  const fs::path targets = dir / "targets.json", fitted = dir / "fitted.rig.json";
  const std::string fit = "fit " + ShellQuote(arm) + " --rig " + ShellQuote(rig) + " --targets " + ShellQuote(targets) + " -o " + ShellQuote(fitted);
  for (const Case& c : {Case{"{\"examples\": [{\"name\": \"bend\", \"pose\": 'p.json'}]}", "1:40: invalid JSON: strings take double quotes, not single quotes"},
                        Case{"{\"examples\": [{\"name\": \"a\\qb\"}]}", "1:26: invalid JSON: invalid escape '\\q' in a string (JSON has \\\" \\\\ \\/ \\b \\f \\n \\r \\t \\uXXXX)"},
                        Case{"{\"examples\": [{name: \"a\"}]}", "1:16: invalid JSON: member names take double quotes"}})
    Check(dir, targets, fit, c, fitted);

  // glTF JSON, as a .gltf and as a GLB's JSON chunk (placed within the chunk).
  const fs::path gltf = dir / "bad.gltf";
  for (const Case& c : {Case{"{\"asset\": {\"version\": \"2.0\"},\n \"nodes\": [{\"name\": \"arm\n\"}]}", "2:21: invalid JSON: unterminated string (a line break before its closing quote)"},
                        Case{"{\"asset\": {\"version\": \"2.0\"}, \"nodes\": [{\"name\": \"\\uD800\"}]}", "1:51: invalid JSON: unpaired UTF-16 surrogate \\uD800 (not followed by a low surrogate \\uDC00-\\uDFFF)"},
                        Case{"{\"asset\": {\"version\": \"2.0\"}} {}", "1:31: invalid JSON: expected the end of the text after the JSON value, got '{'"}})
    Check(dir, gltf, "info " + ShellQuote(gltf), c, dir / "none");
  std::string json = "{\"asset\": {\"version\": \"2.0\"}, \"scene\": 0 0}";
  while (json.size() % 4) json.push_back(' ');
  std::string glb = "glTF";
  auto u32 = [&](std::uint32_t v) {
    for (int b = 0; b < 4; ++b) glb.push_back(static_cast<char>((v >> (8 * b)) & 0xFF));
  };
  u32(2);
  u32(static_cast<std::uint32_t>(12 + 8 + json.size()));
  u32(static_cast<std::uint32_t>(json.size()));
  u32(0x4E4F534Au);
  glb += json;
  const fs::path bad_glb = dir / "bad.glb", baked = dir / "baked.glb";
  WriteText(bad_glb, glb);
  fs::remove(baked);
  const auto r = Exo("bake " + ShellQuote(bad_glb) + " -o " + ShellQuote(baked));
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find(bad_glb.string() + " (JSON chunk):1:42: invalid JSON: expected ',' or '}' after an object member, got '0'\n"),
            std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(baked));
}

}  // namespace
}  // namespace exo::test
