// Scripts (viewer/app/script.h) read without a window: every error names the file, the line and
// the column, and for a field that is wrong, its JSON path.
#include <gtest/gtest.h>

#include <string>

#include "app/script.h"
#include "test_util.h"

namespace exo::test {
namespace {

std::string ScriptError(const std::string& name, const std::string& text) {
  const auto dir = TempDir("viewer_app_script");
  WriteText(dir / name, text);
  try {
    viewer::ReadScript(dir / name);
  } catch (const std::exception& e) {
    const std::string what = e.what();
    const std::string file = (dir / name).string();
    EXPECT_EQ(what.compare(0, file.size(), file), 0) << what;  // the file first
    return what.substr(what.find(name));
  }
  ADD_FAILURE() << name << " was read without an error";
  return "";
}

TEST(ViewerScript, ReadsEveryActionKind) {
  const auto dir = TempDir("viewer_app_script_ok");
  WriteText(dir / "ok.json", R"([
    {"action": "open", "path": "arm.obj"},
    {"action": "set", "pointer": "/deformers/0/scale", "value": [1, 0.2]},
    {"action": "drag_point", "deformer": 0, "points": [1, 5], "delta_px": [40, -2], "constraint": "x"},
    {"action": "undo", "expect_error": "nothing"},
    {"action": "frames", "count": 3, "step": 0.5},
    {"action": "check", "modified": true, "warnings": 1, "selected_points": 2}
  ])");
  const auto actions = viewer::ReadScript(dir / "ok.json");
  ASSERT_EQ(actions.size(), 6u);
  using K = viewer::ScriptAction::Kind;
  EXPECT_EQ(actions[0].kind, K::kOpen);
  EXPECT_EQ(actions[0].path, dir / "arm.obj");  // relative to the script
  EXPECT_EQ(actions[1].pointer, "/deformers/0/scale");
  EXPECT_EQ(actions[1].value, nlohmann::json::array({1, 0.2}));
  EXPECT_EQ(actions[2].points, (std::vector<int>{1, 5}));
  EXPECT_EQ(actions[2].delta_px, Eigen::Vector2f(40, -2));
  EXPECT_EQ(actions[2].constraint, "x");
  EXPECT_EQ(actions[3].expect_error, "nothing");
  EXPECT_EQ(actions[4].index, 3);
  EXPECT_EQ(actions[4].seconds, 0.5);
  EXPECT_EQ(actions[5].check_modified, true);
  EXPECT_EQ(actions[5].check_warnings, 1);
  EXPECT_EQ(actions[5].check_selected_points, 2);
}

TEST(ViewerScript, ASyntaxErrorNamesTheLineAndColumn) {
  // Line 3, column 21: the closing brace after a trailing comma.
  EXPECT_EQ(ScriptError("syntax.json", "[\n  {\"action\": \"undo\"},\n  {\"action\": \"redo\",}\n]\n")
                .substr(0, std::string("syntax.json:3:21: invalid JSON").size()),
            "syntax.json:3:21: invalid JSON");
}

TEST(ViewerScript, AWrongFieldNamesTheLineColumnAndPath) {
  struct Case {
    std::string text, expected;
  };
  const Case cases[] = {
      {"[\n  {\"action\": \"undo\"},\n  {\"action\": \"jump\"}\n]", "bad.json:3:4: [1].action: \"jump\" is not one of"},
      {"[{\"action\": \"undo\",\n  \"extra\": 1}]", "bad.json:2:3: [0].extra: unknown field"},
      {"{\"action\": \"undo\"}", "bad.json:1:1: (root): expected an array"},
      {"[\n {\"action\": \"drag_point\", \"deformer\": 0,\n  \"delta_px\": [1, \"a\"]}]", "bad.json:3:19: [0].delta_px[1]:"},
      {"[{\"action\": \"frames\", \"count\": 0}]", "bad.json:1:23: [0].count: expected at least 1"},
      {"[{\"action\": \"set\",\n \"value\": 1}]", "bad.json:1:2: [0].pointer: missing"},
  };
  for (const Case& c : cases) {
    const std::string e = ScriptError("bad.json", c.text);
    EXPECT_EQ(e.substr(0, c.expected.size()), c.expected) << c.text;
  }
}

}  // namespace
}  // namespace exo::test
