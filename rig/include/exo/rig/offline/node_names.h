// exo/rig/offline/node_names.h — how rig files, pose files and messages refer to the nodes of a
// character (docs/rig.md, "Conventions").
//
// A node whose glTF name is its own (no other node has it) is referred to by that name; every
// other node — unnamed, sharing its name with another node, or named like a reference itself — by
// `nodes[N]`, N its glTF node index. `nodes[N]` names any node, named or not. Every reader and
// writer of joint references goes through NodeNames, so a reference written is one that reads back.
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <string_view>
#include <vector>

#include "exo/rig/scene.h"

namespace exo::rig {

class NodeNames {
 public:
  explicit NodeNames(const Scene& scene);

  /// The reference of a skeleton joint: its name, or `nodes[N]`.
  const std::string& Reference(std::int32_t joint) const { return references_[static_cast<std::size_t>(joint)]; }
  /// The skeleton joint a reference names, or -1 with the reason in *why: `no node named "x"`,
  /// `no node nodes[999] (the character has 19 nodes)`, `"Bone" names 3 nodes (nodes[2], nodes[5],
  /// nodes[7]); refer to one as nodes[N]`.
  std::int32_t Find(std::string_view reference, std::string* why = nullptr) const;

  /// The glTF node index N of `nodes[N]`, or -1 when `reference` is not of that form.
  static long long ParseIndex(std::string_view reference);

 private:
  std::vector<std::string> references_;                    // #J
  std::vector<std::int32_t> joint_of_node_;                 // #nodes
  std::vector<std::int32_t> node_of_joint_;                 // #J
  std::map<std::string, std::vector<std::int32_t>, std::less<>> by_name_;  // glTF name → joints
};

}  // namespace exo::rig
