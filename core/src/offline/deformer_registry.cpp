// The deformer types a spec may name: one line per type. Each factory reads its entry's fields
// (and fails with the JSON path on bad ones); MakeDeformer rejects the fields it did not read.
#include "exo/core/offline/deformer.h"

namespace exo::core {

std::unique_ptr<Deformer> MakeTaperDeformer(const SpecNode& entry);
std::unique_ptr<Deformer> MakeFfdDeformer(const SpecNode& entry);

namespace {
struct Registration {
  std::string_view type;
  std::unique_ptr<Deformer> (*make)(const SpecNode& entry);
};
constexpr Registration kDeformers[] = {
    {"taper", MakeTaperDeformer},
    {"ffd", MakeFfdDeformer},
};
}  // namespace

std::unique_ptr<Deformer> MakeDeformerOfType(const std::string& type, const SpecNode& entry) {
  for (const auto& r : kDeformers)
    if (r.type == type) return r.make(entry);
  return nullptr;
}

std::vector<std::string_view> DeformerTypes() {
  std::vector<std::string_view> out;
  for (const auto& r : kDeformers) out.push_back(r.type);
  return out;
}

}  // namespace exo::core
