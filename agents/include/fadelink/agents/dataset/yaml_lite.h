// A reader for the YAML subset of the OPV2V family's metadata files (what PyYAML's yaml.dump
// writes for OpenCDA's dumper): block mappings, block sequences (also "- - a" and "- key: v"),
// flow sequences and mappings on one or more lines ([a, b], {}, {a: 1}), plain, single- and
// double-quoted scalars, comments, a leading "---". Anchors, aliases, tags, block scalars
// (| and >) and multi-line plain scalars are rejected with kUnsupported. Own code rather than
// yaml-cpp: these files use a dozen constructs, a fuzzed reader of them is 300 lines, and it
// adds no dependency to setup.sh or the installed package's find_package list.
#pragma once

#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "fadelink/core/status.h"

namespace fadelink::agents {

class YamlNode {
 public:
  enum class Kind { kNull, kScalar, kSequence, kMap };

  Kind kind() const { return kind_; }
  int line() const { return line_; }  // 1-based line where the node starts
  bool is_map() const { return kind_ == Kind::kMap; }
  bool is_sequence() const { return kind_ == Kind::kSequence; }
  bool is_scalar() const { return kind_ == Kind::kScalar; }
  const std::string& scalar() const { return scalar_; }
  const std::vector<YamlNode>& items() const { return items_; }  // a sequence's
  const std::vector<std::pair<std::string, YamlNode>>& entries() const { return entries_; }
  // A map's value for `key`, or nullptr.
  const YamlNode* Find(std::string_view key) const;

 private:
  friend class YamlParser;
  Kind kind_ = Kind::kNull;
  int line_ = 0;
  std::string scalar_;
  std::vector<YamlNode> items_;
  std::vector<std::pair<std::string, YamlNode>> entries_;
};

// Parses one document. Errors name `name` and the line: kParseError for bad indentation, an
// unclosed bracket or quote, a duplicate key; kUnsupported for the constructs above.
StatusOr<YamlNode> ParseYaml(std::string_view text, const std::string& name);
StatusOr<YamlNode> ReadYamlFile(const std::string& path);

}  // namespace fadelink::agents
