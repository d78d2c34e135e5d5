// Node references (exo/rig/offline/node_names.h): unique names, nodes[N] for the rest, and the
// errors of a reference that names no node or several.
#include <gtest/gtest.h>

#include "exo/rig/offline/node_names.h"

namespace exo::rig {
namespace {

// Six nodes whose skeleton order differs from their glTF order (joint j is node 5 − j).
Scene SixNodes() {
  Scene s;
  s.skeleton.names = {"root", "", "Bone", "Bone", "nodes[7]", "leaf"};
  s.skeleton.parents = {-1, 0, 1, 1, 0, 4};
  s.skeleton.rest.resize(6);
  s.node_of_joint = {5, 4, 3, 2, 1, 0};
  s.joint_of_node = {5, 4, 3, 2, 1, 0};
  return s;
}

TEST(NodeNames, AUniqueNameIsItsOwnReferenceEveryOtherNodeIsItsGltfIndex) {
  const NodeNames n(SixNodes());
  EXPECT_EQ(n.Reference(0), "root");
  EXPECT_EQ(n.Reference(1), "nodes[4]");  // unnamed
  EXPECT_EQ(n.Reference(2), "nodes[3]");  // a shared name
  EXPECT_EQ(n.Reference(3), "nodes[2]");
  EXPECT_EQ(n.Reference(4), "nodes[1]");  // named like a reference
  EXPECT_EQ(n.Reference(5), "leaf");
  // Every reference reads back to its joint; nodes[N] names named nodes too.
  for (std::int32_t j = 0; j < 6; ++j) EXPECT_EQ(n.Find(n.Reference(j)), j) << j;
  EXPECT_EQ(n.Find("nodes[5]"), 0);
  EXPECT_EQ(n.Find("nodes[0]"), 5);
  EXPECT_EQ(n.Find("nodes[7]"), -1);  // an index, not the name of joint 4
}

TEST(NodeNames, AReferenceToNoNodeOrToSeveralSaysWhy) {
  const NodeNames n(SixNodes());
  std::string why;
  EXPECT_EQ(n.Find("forearm_L", &why), -1);
  EXPECT_EQ(why, "no node named \"forearm_L\"");
  EXPECT_EQ(n.Find("nodes[999]", &why), -1);
  EXPECT_EQ(why, "no node nodes[999] (the character has 6 nodes)");
  EXPECT_EQ(n.Find("Bone", &why), -1);
  EXPECT_EQ(why, "\"Bone\" names 2 nodes (nodes[3], nodes[2]); refer to one as nodes[N]");
  EXPECT_EQ(n.Find("", &why), -1);
  EXPECT_NE(why.find("a joint is required"), std::string::npos);
  for (const char* odd : {"nodes[]", "nodes[-1]", "nodes[01]", "nodes[1", "nodes[1]x", "nodes[a]"}) {
    EXPECT_EQ(NodeNames::ParseIndex(odd), -1) << odd;
    EXPECT_EQ(n.Find(odd, &why), -1) << odd;
    EXPECT_EQ(why, "no node named \"" + std::string(odd) + "\"") << odd;
  }
  EXPECT_EQ(NodeNames::ParseIndex("nodes[12]"), 12);
}

TEST(NodeNames, ASceneWithoutNodeMapsCountsJointsAsNodes) {
  Scene s = SixNodes();
  s.node_of_joint.clear();
  s.joint_of_node.clear();
  const NodeNames n(s);
  EXPECT_EQ(n.Reference(1), "nodes[1]");
  EXPECT_EQ(n.Find("nodes[3]"), 3);
}

}  // namespace
}  // namespace exo::rig
