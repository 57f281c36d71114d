#include "fadelink/agents/dataset/yaml_lite.h"

#include <catch2/catch.hpp>

namespace fadelink::agents {
namespace {

using Catch::Matchers::Contains;

TEST_CASE("YAML as PyYAML's yaml.dump writes it", "[agents][dataset]") {
  const char* text =
      "# OpenCDA\n"
      "ego_speed: 18.5\n"
      "lidar_pose:\n"
      "- 1.0\n"
      "- -2.5\n"
      "plan_trajectory:\n"
      "- - 1.0\n"
      "  - 2.0\n"
      "- - 3.0\n"
      "  - 4.0\n"
      "vehicles:\n"
      "  12:\n"
      "    angle: [0.0, 90.0, 0.0]\n"
      "    color: '0, 0, 255'   # comment\n"
      "    name: \"a # b\"\n"
      "  7: {}\n"
      "list_of_maps:\n"
      "- k: 1\n"
      "  j: [1, [2,\n"
      "     3]]\n"
      "- ~\n"
      "empty:\n";
  auto root = ParseYaml(text, "a.yaml");
  REQUIRE(root.ok());
  CHECK(root->Find("ego_speed")->scalar() == "18.5");
  const YamlNode* pose = root->Find("lidar_pose");
  REQUIRE(pose->is_sequence());
  REQUIRE(pose->items().size() == 2);
  CHECK(pose->items()[1].scalar() == "-2.5");
  CHECK(pose->line() == 3);
  const YamlNode* plan = root->Find("plan_trajectory");
  REQUIRE(plan->items().size() == 2);
  CHECK(plan->items()[1].items()[1].scalar() == "4.0");
  const YamlNode* v = root->Find("vehicles");
  REQUIRE(v->entries().size() == 2);
  CHECK(v->entries()[0].first == "12");
  CHECK(v->Find("12")->Find("angle")->items()[1].scalar() == "90.0");
  CHECK(v->Find("12")->Find("color")->scalar() == "0, 0, 255");
  CHECK(v->Find("12")->Find("name")->scalar() == "a # b");
  CHECK(v->Find("7")->is_map());
  CHECK(v->Find("7")->entries().empty());
  const YamlNode* l = root->Find("list_of_maps");
  REQUIRE(l->items().size() == 2);
  CHECK(l->items()[0].Find("j")->items()[1].items()[1].scalar() == "3");
  CHECK(l->items()[1].kind() == YamlNode::Kind::kNull);
  CHECK(root->Find("empty")->kind() == YamlNode::Kind::kNull);
}

TEST_CASE("bad YAML is an error naming the file and line", "[agents][dataset]") {
  const auto err = [](const char* text) { return ParseYaml(text, "b.yaml").status(); };
  Status s = err("a:\n  b: 1\n c: 2\n");
  CHECK(s.code() == StatusCode::kParseError);
  CHECK_THAT(s.message(), Contains("b.yaml:3:"));
  s = err("a: 1\nb: 2\na: 3\n");
  CHECK(s.code() == StatusCode::kParseError);
  CHECK_THAT(s.message(), Contains("b.yaml:3:") && Contains("duplicate key 'a'"));
  s = err("a: &x 1\nb: *x\n");
  CHECK(s.code() == StatusCode::kUnsupported);
  CHECK_THAT(s.message(), Contains("b.yaml:1:"));
  s = err("a: [1, 2\n");
  CHECK(s.code() == StatusCode::kTruncated);
  s = err("a: !!python/tuple [1, 2]\n");
  CHECK(s.code() == StatusCode::kUnsupported);
  s = err("a: |\n  text\n");
  CHECK(s.code() == StatusCode::kUnsupported);
  s = err("a: 'open\n");
  CHECK(s.code() == StatusCode::kParseError);
  s = err("a:\n\tb: 1\n");
  CHECK_THAT(s.message(), Contains("b.yaml:2:") && Contains("tab"));
  std::string deep;
  for (int i = 0; i < 100; ++i) deep += "[";
  CHECK(err(("a: " + deep).c_str()).code() == StatusCode::kUnsupported);
}

}  // namespace
}  // namespace fadelink::agents
