#include "fadelink/agents/dataset/yaml_lite.h"

#include <cstring>
#include <fstream>
#include <set>
#include <sstream>

namespace fadelink::agents {

const YamlNode* YamlNode::Find(std::string_view key) const {
  for (const auto& [k, v] : entries_)
    if (k == key) return &v;
  return nullptr;
}

class YamlParser {
 public:
  YamlParser(const std::string& name) : name_(name) {}
  Status Parse(std::string_view text, YamlNode* root);

 private:
  static constexpr int kMaxDepth = 64;
  struct Line {
    int indent;
    std::string text;  // without indentation, comment and trailing blanks
    int no;
  };

  Status Error(StatusCode code, int line, const std::string& what) const {
    return Status(code, name_ + ":" + std::to_string(line) + ": " + what);
  }
  Status SplitLines(std::string_view text);
  Status Node(int indent, int depth, YamlNode* out);
  Status Sequence(int indent, int depth, YamlNode* out);
  Status Map(int indent, int depth, YamlNode* out);
  Status Inline(std::string_view text, int line, int depth, YamlNode* out);
  Status Flow(std::string_view text, size_t* pos, int line, int depth, YamlNode* out);
  Status Scalar(std::string_view text, int line, YamlNode* out);
  // Index of the ':' ending a block mapping key, or npos.
  static size_t KeyColon(std::string_view text);
  static bool IsItem(std::string_view t) { return t == "-" || t.rfind("- ", 0) == 0; }

  const std::string& name_;
  std::vector<Line> lines_;
  size_t i_ = 0;
};

namespace {

std::string_view Trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t' || s.back() == '\r'))
    s.remove_suffix(1);
  return s;
}

// Where a quoted scalar starting at text[0] ends (index after the closing quote), or npos.
size_t QuoteEnd(std::string_view text) {
  const char q = text[0];
  for (size_t i = 1; i < text.size(); ++i) {
    if (q == '"' && text[i] == '\\') {
      ++i;
    } else if (text[i] == q) {
      if (q == '\'' && i + 1 < text.size() && text[i + 1] == '\'') {
        ++i;  // '' is an escaped quote
      } else {
        return i + 1;
      }
    }
  }
  return std::string_view::npos;
}

bool QuoteMayStart(std::string_view text, size_t i) {
  return i == 0 || text[i - 1] == ' ' || text[i - 1] == '[' || text[i - 1] == '{' ||
         text[i - 1] == ',' || text[i - 1] == ':' || text[i - 1] == '-';
}

}  // namespace

Status YamlParser::SplitLines(std::string_view text) {
  int no = 0;
  size_t pos = 0;
  while (pos < text.size()) {
    const size_t end = std::min(text.find('\n', pos), text.size());
    std::string_view line = text.substr(pos, end - pos);
    pos = end + 1;
    ++no;
    int indent = 0;
    while (static_cast<size_t>(indent) < line.size() && line[indent] == ' ') ++indent;
    if (static_cast<size_t>(indent) < line.size() && line[indent] == '\t')
      return Error(StatusCode::kParseError, no, "a tab in the indentation");
    line.remove_prefix(static_cast<size_t>(indent));
    // Cut a comment: '#' at the start or after a blank, outside quotes.
    for (size_t i = 0; i < line.size(); ++i) {
      if ((line[i] == '"' || line[i] == '\'') && QuoteMayStart(line, i)) {
        const size_t e = QuoteEnd(line.substr(i));
        if (e == std::string_view::npos) break;  // reported when the scalar is parsed
        i += e - 1;
      } else if (line[i] == '#' && (i == 0 || line[i - 1] == ' ' || line[i - 1] == '\t')) {
        line = line.substr(0, i);
        break;
      }
    }
    line = Trim(line);
    if (line.empty()) continue;
    if (lines_.empty() && line.rfind("---", 0) == 0 && Trim(line.substr(3)).empty()) continue;
    if (line == "...") break;
    if (line == "---") return Error(StatusCode::kUnsupported, no, "a second document");
    lines_.push_back({indent, std::string(line), no});
  }
  return OkStatus();
}

size_t YamlParser::KeyColon(std::string_view t) {
  if (t.empty() || t[0] == '[' || t[0] == '{') return std::string_view::npos;
  size_t i = 0;
  if (t[0] == '"' || t[0] == '\'') {
    i = QuoteEnd(t);
    if (i == std::string_view::npos) return i;
  }
  for (; i < t.size(); ++i)
    if (t[i] == ':' && (i + 1 == t.size() || t[i + 1] == ' ')) return i;
  return std::string_view::npos;
}

Status YamlParser::Parse(std::string_view text, YamlNode* root) {
  FADELINK_RETURN_IF_ERROR(SplitLines(text));
  if (lines_.empty()) return OkStatus();  // an empty document is null
  FADELINK_RETURN_IF_ERROR(Node(lines_[0].indent, 0, root));
  if (i_ < lines_.size())
    return Error(StatusCode::kParseError, lines_[i_].no, "bad indentation (ends the document)");
  return OkStatus();
}

Status YamlParser::Node(int indent, int depth, YamlNode* out) {
  if (depth > kMaxDepth) return Error(StatusCode::kUnsupported, lines_[i_].no, "nested too deep");
  const Line& l = lines_[i_];
  if (IsItem(l.text)) return Sequence(indent, depth, out);
  if (KeyColon(l.text) != std::string_view::npos) return Map(indent, depth, out);
  // A lone value: a scalar or a flow collection, which may continue on the next lines.
  std::string text = l.text;
  const int no = l.no;
  ++i_;
  if (!text.empty() && (text[0] == '[' || text[0] == '{'))
    while (i_ < lines_.size() && lines_[i_].indent > indent - 1 &&
           Inline(text, no, depth, out).code() == StatusCode::kTruncated)
      text += " " + lines_[i_++].text;
  if (i_ < lines_.size() && lines_[i_].indent > indent)
    return Error(StatusCode::kUnsupported, lines_[i_].no, "a multi-line plain scalar");
  return Inline(text, no, depth, out);
}

Status YamlParser::Sequence(int indent, int depth, YamlNode* out) {
  out->kind_ = YamlNode::Kind::kSequence;
  out->line_ = lines_[i_].no;
  while (i_ < lines_.size() && lines_[i_].indent == indent && IsItem(lines_[i_].text)) {
    Line& l = lines_[i_];
    const std::string_view rest = Trim(std::string_view(l.text).substr(1));
    out->items_.emplace_back();
    YamlNode& item = out->items_.back();
    item.line_ = l.no;
    if (rest.empty()) {
      ++i_;
      if (i_ < lines_.size() && lines_[i_].indent > indent)
        FADELINK_RETURN_IF_ERROR(Node(lines_[i_].indent, depth + 1, &item));
      continue;
    }
    // "- x": the rest is a node indented where it starts ("- - a", "- key: v" + more keys).
    l.indent = indent + static_cast<int>(l.text.size() - rest.size());
    l.text = std::string(rest);
    FADELINK_RETURN_IF_ERROR(Node(l.indent, depth + 1, &item));
  }
  if (i_ < lines_.size() && lines_[i_].indent > indent)
    return Error(StatusCode::kParseError, lines_[i_].no, "bad indentation in a sequence");
  return OkStatus();
}

Status YamlParser::Map(int indent, int depth, YamlNode* out) {
  out->kind_ = YamlNode::Kind::kMap;
  out->line_ = lines_[i_].no;
  std::set<std::string> keys;
  while (i_ < lines_.size() && lines_[i_].indent == indent) {
    const Line& l = lines_[i_];
    if (IsItem(l.text))
      return Error(StatusCode::kParseError, l.no, "a sequence item among mapping keys");
    const size_t colon = KeyColon(l.text);
    if (colon == std::string_view::npos)
      return Error(StatusCode::kParseError, l.no, "expected 'key: value', got '" + l.text + "'");
    YamlNode key;
    FADELINK_RETURN_IF_ERROR(Scalar(Trim(std::string_view(l.text).substr(0, colon)), l.no, &key));
    if (!keys.insert(key.scalar_).second)
      return Error(StatusCode::kParseError, l.no, "duplicate key '" + key.scalar_ + "'");
    out->entries_.emplace_back(key.scalar_, YamlNode());
    YamlNode& value = out->entries_.back().second;
    value.line_ = l.no;
    const std::string rest(Trim(std::string_view(l.text).substr(colon + 1)));
    const int no = l.no;
    if (rest.empty()) {
      ++i_;
      // PyYAML puts a block sequence under a key at the key's own indentation.
      if (i_ < lines_.size() &&
          (lines_[i_].indent > indent || (lines_[i_].indent == indent && IsItem(lines_[i_].text))))
        FADELINK_RETURN_IF_ERROR(Node(lines_[i_].indent, depth + 1, &value));
      value.line_ = no;  // errors about the value point at its key
      continue;
    }
    lines_[i_].text = rest;
    lines_[i_].indent = indent + 1;  // continuation lines of a flow value must be deeper
    FADELINK_RETURN_IF_ERROR(Node(indent + 1, depth + 1, &value));
    value.line_ = no;
  }
  if (i_ < lines_.size() && lines_[i_].indent > indent)
    return Error(StatusCode::kParseError, lines_[i_].no, "bad indentation in a mapping");
  return OkStatus();
}

Status YamlParser::Inline(std::string_view text, int line, int depth, YamlNode* out) {
  *out = YamlNode();
  out->line_ = line;
  if (!text.empty() && (text[0] == '[' || text[0] == '{')) {
    size_t pos = 0;
    FADELINK_RETURN_IF_ERROR(Flow(text, &pos, line, depth, out));
    if (!Trim(text.substr(pos)).empty())
      return Error(StatusCode::kParseError, line, "text after a flow collection");
    return OkStatus();
  }
  return Scalar(text, line, out);
}

Status YamlParser::Flow(std::string_view t, size_t* pos, int line, int depth, YamlNode* out) {
  if (depth > kMaxDepth) return Error(StatusCode::kUnsupported, line, "nested too deep");
  const char open = t[*pos], close = open == '[' ? ']' : '}';
  out->kind_ = open == '[' ? YamlNode::Kind::kSequence : YamlNode::Kind::kMap;
  out->line_ = line;
  ++*pos;
  const auto skip = [&] {
    while (*pos < t.size() && t[*pos] == ' ') ++*pos;
  };
  // One element: a nested collection, a quoted scalar or plain text up to a delimiter.
  const auto element = [&](const char* stops, YamlNode* node) -> Status {
    skip();
    if (*pos >= t.size()) return Error(StatusCode::kTruncated, line, "an unclosed flow collection");
    if (t[*pos] == '[' || t[*pos] == '{') return Flow(t, pos, line, depth + 1, node);
    size_t end = *pos;
    if (t[end] == '"' || t[end] == '\'') {
      const size_t q = QuoteEnd(t.substr(end));
      if (q == std::string_view::npos)
        return Error(StatusCode::kParseError, line, "an unclosed quote");
      end += q;
    } else {
      while (end < t.size() && !std::strchr(stops, t[end])) ++end;
    }
    FADELINK_RETURN_IF_ERROR(Scalar(Trim(t.substr(*pos, end - *pos)), line, node));
    *pos = end;
    return OkStatus();
  };
  std::set<std::string> keys;
  skip();
  if (*pos < t.size() && t[*pos] == close) {
    ++*pos;
    return OkStatus();
  }
  while (true) {
    if (open == '[') {
      out->items_.emplace_back();
      FADELINK_RETURN_IF_ERROR(element(",]", &out->items_.back()));
    } else {
      YamlNode key;
      FADELINK_RETURN_IF_ERROR(element(":,}", &key));
      if (key.kind_ != YamlNode::Kind::kScalar && key.kind_ != YamlNode::Kind::kNull)
        return Error(StatusCode::kUnsupported, line, "a collection as a mapping key");
      if (!keys.insert(key.scalar_).second)
        return Error(StatusCode::kParseError, line, "duplicate key '" + key.scalar_ + "'");
      skip();
      if (*pos >= t.size() || t[*pos] != ':')
        return Error(*pos >= t.size() ? StatusCode::kTruncated : StatusCode::kParseError, line,
                     "expected ':' after a flow mapping key");
      ++*pos;
      out->entries_.emplace_back(key.scalar_, YamlNode());
      FADELINK_RETURN_IF_ERROR(element(",}", &out->entries_.back().second));
    }
    skip();
    if (*pos >= t.size()) return Error(StatusCode::kTruncated, line, "an unclosed flow collection");
    if (t[*pos] == close) {
      ++*pos;
      return OkStatus();
    }
    if (t[*pos] != ',')
      return Error(StatusCode::kParseError, line,
                   std::string("expected ',' or '") + close + "' in a flow collection");
    ++*pos;
    skip();
    if (*pos < t.size() && t[*pos] == close) {  // a trailing comma
      ++*pos;
      return OkStatus();
    }
  }
}

Status YamlParser::Scalar(std::string_view t, int line, YamlNode* out) {
  out->line_ = line;
  if (t.empty() || t == "~" || t == "null" || t == "Null" || t == "NULL") {
    out->kind_ = YamlNode::Kind::kNull;
    return OkStatus();
  }
  out->kind_ = YamlNode::Kind::kScalar;
  if (t[0] == '&' || t[0] == '*' || t[0] == '!')
    return Error(StatusCode::kUnsupported, line,
                 std::string("YAML ") + (t[0] == '!' ? "tags" : "anchors and aliases") + " ('" +
                     std::string(t.substr(0, 40)) + "')");
  if (t[0] == '|' || t[0] == '>') return Error(StatusCode::kUnsupported, line, "a block scalar");
  if (t[0] != '"' && t[0] != '\'') {
    out->scalar_ = std::string(t);
    return OkStatus();
  }
  const size_t end = QuoteEnd(t);
  if (end == std::string_view::npos)
    return Error(StatusCode::kParseError, line, "an unclosed quote");
  if (end != t.size()) return Error(StatusCode::kParseError, line, "text after a quoted scalar");
  std::string s;
  for (size_t i = 1; i + 1 < end; ++i) {
    if (t[0] == '\'' && t[i] == '\'') {
      ++i;  // ''
    } else if (t[0] == '"' && t[i] == '\\') {
      const char c = t[++i];
      s.push_back(c == 'n' ? '\n' : c == 't' ? '\t' : c == '0' ? '\0' : c);
      continue;
    }
    s.push_back(t[i]);
  }
  out->scalar_ = std::move(s);
  return OkStatus();
}

StatusOr<YamlNode> ParseYaml(std::string_view text, const std::string& name) {
  YamlParser parser(name);
  YamlNode root;
  FADELINK_RETURN_IF_ERROR(parser.Parse(text, &root));
  return root;
}

StatusOr<YamlNode> ReadYamlFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return Status(StatusCode::kNotFound, "cannot open '" + path + "'");
  std::ostringstream ss;
  ss << in.rdbuf();
  if (in.bad()) return Status(StatusCode::kIoError, "cannot read '" + path + "'");
  return ParseYaml(ss.view(), path);
}

}  // namespace fadelink::agents
