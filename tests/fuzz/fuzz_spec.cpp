// libFuzzer target: the deformer spec JSON (docs/deform-spec.md): ParseSpecText then
// ParseDeformStack (every entry's reading and checks, which read the OBJ files an entry names).
// Specs name their files relative to the spec: the fuzzer's spec is taken to be in assets/demo/
// of the source tree, like the bundled specs it starts from, so their cages and deformed cages
// (and the cage sidecar) are read. Traps on a syntax error told without exoskin's words.
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <string_view>

#include "exo/core/offline/deformer.h"
#include "exo/core/offline/error.h"
#include "exo/core/offline/spec_node.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const std::filesystem::path spec = std::filesystem::path(EXO_SOURCE_DIR) / "assets/demo/fuzz.json";
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  try {
    const exo::core::SpecNode root = exo::core::ParseSpecText(text, spec);
    const exo::core::DeformStack stack = exo::core::ParseDeformStack(root);
    (void)stack;
  } catch (const exo::core::InputError& e) {
    // A syntax error is always found again and told in exoskin's words ("invalid JSON" alone
    // would mean the scanner and the JSON library disagree).
    const std::string_view m(e.what());
    if (m.ends_with(": invalid JSON")) __builtin_trap();
  }
  return 0;
}
