#include "fadelink/agents/dataset/pcd.h"

#include <bit>
#include <catch2/catch.hpp>
#include <cstring>

namespace fadelink::agents {
namespace {

using Catch::Matchers::Contains;

std::string Header(const char* fields, const char* size, const char* type, int n,
                   const char* data) {
  std::string count;
  for (const char* f = fields; *f; ++f)
    if (*f == ' ') count += "1 ";
  count += "1";
  return std::string("VERSION 0.7\nFIELDS ") + fields + "\nSIZE " + size + "\nTYPE " + type +
         "\nCOUNT " + count + "\nWIDTH " + std::to_string(n) + "\nHEIGHT 1\nPOINTS " +
         std::to_string(n) + "\nDATA " + data + "\n";
}

TEST_CASE("ASCII PCD is written as open3d writes it and reads back exactly", "[agents][dataset]") {
  const std::vector<float> xyz = {1.5f, -2.25f, 0.1f, 123.456789f, -0.000123f, 7.0f};
  const std::vector<float> intensity = {1.0f, 0.5f};
  std::string text;
  AppendPcdAscii(xyz, intensity, &text);
  CHECK(text.rfind("# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS x y z rgb\n"
                   "SIZE 4 4 4 4\nTYPE F F F F\nCOUNT 1 1 1 1\nWIDTH 2\nHEIGHT 1\n"
                   "VIEWPOINT 0 0 0 1 0 0 0\nPOINTS 2\nDATA ascii\n1.5 -2.25 0.1000000015 ",
                   0) == 0);
  PcdPoints p;
  REQUIRE(ParsePcd(text, "a.pcd", &p).ok());
  REQUIRE(p.size() == 2);
  CHECK(p.xyz == xyz);  // %.10g keeps every float
  CHECK(p.has_intensity);
  CHECK(p.intensity[0] == 1.0f);
  CHECK(p.intensity[1] == 127.0f / 255.0f);  // 8 bits, truncated as open3d does
}

TEST_CASE("the intensity is the red channel of the packed rgb float", "[agents][dataset]") {
  CHECK(std::bit_cast<uint32_t>(PackIntensity(1.0f)) == 0x00FF0000u);
  CHECK(std::bit_cast<uint32_t>(PackIntensity(0.0f)) == 0u);
  CHECK(std::bit_cast<uint32_t>(PackIntensity(2.0f)) == 0x00FF0000u);  // clamped
  CHECK(UnpackIntensity(PackIntensity(0.2f)) == 51.0f / 255.0f);
}

TEST_CASE("binary PCD with x y z intensity and other fields reads", "[agents][dataset]") {
  std::string b = Header("x y z intensity ring", "4 4 4 4 2", "F F F F U", 2, "binary");
  const float v[2][4] = {{1, 2, 3, 0.25f}, {-4, 5, -6, 17}};
  for (const auto& row : v) {
    b.append(reinterpret_cast<const char*>(row), 16);
    b.append("\x03\x00", 2);
  }
  PcdPoints p;
  REQUIRE(ParsePcd(b, "b.pcd", &p).ok());
  REQUIRE(p.size() == 2);
  CHECK(p.xyz == std::vector<float>{1, 2, 3, -4, 5, -6});
  CHECK(p.intensity == std::vector<float>{0.25f, 17});  // taken as is
}

TEST_CASE("non-finite points are dropped and counted", "[agents][dataset]") {
  PcdPoints p;
  REQUIRE(
      ParsePcd(Header("x y z", "4 4 4", "F F F", 2, "ascii") + "1 2 3\nnan nan nan\n", "n.pcd", &p)
          .ok());
  CHECK(p.size() == 1);
  CHECK(p.dropped == 1);
  CHECK_FALSE(p.has_intensity);
}

TEST_CASE("bad PCD input is an error naming the file and line", "[agents][dataset]") {
  PcdPoints p;
  Status s =
      ParsePcd(Header("x y z rgb", "4 4 4 4", "F F F F", 3, "ascii") + "1 2 3 0\n", "t.pcd", &p);
  CHECK(s.code() == StatusCode::kTruncated);
  CHECK_THAT(s.message(), Contains("t.pcd:") && Contains("after 1 of 3 points"));

  s = ParsePcd(Header("x y z", "4 4 4", "F F F", 2, "ascii") + "1 2 3\n4 x 6\n", "v.pcd", &p);
  CHECK(s.code() == StatusCode::kParseError);
  CHECK_THAT(s.message(), Contains("v.pcd:11:") && Contains("field y"));

  s = ParsePcd(Header("x y z", "4 4 4", "F F F", 2, "ascii") + "1 2\n", "c.pcd", &p);
  CHECK(s.code() == StatusCode::kParseError);

  std::string bin = Header("x y z", "4 4 4", "F F F", 2, "binary") + std::string(20, '\0');
  s = ParsePcd(bin, "b.pcd", &p);
  CHECK(s.code() == StatusCode::kTruncated);
  CHECK_THAT(s.message(), Contains("1 of 2 points"));

  s = ParsePcd(Header("x y z", "4 4 4", "F F F", 1, "binary_compressed"), "z.pcd", &p);
  CHECK(s.code() == StatusCode::kUnsupported);

  s = ParsePcd(Header("a b c", "4 4 4", "F F F", 1, "ascii") + "1 2 3\n", "f.pcd", &p);
  CHECK(s.code() == StatusCode::kUnsupported);

  s = ParsePcd("ply\nformat ascii 1.0\n", "p.pcd", &p);
  CHECK(s.code() == StatusCode::kBadMagic);
  CHECK_THAT(s.message(), Contains("p.pcd:1:"));

  s = ParsePcd("VERSION 0.7\nFIELDS x y z\nSIZE 4 4\n", "s.pcd", &p);
  CHECK(s.code() == StatusCode::kParseError);
  CHECK_THAT(s.message(), Contains("s.pcd:3:"));

  CHECK(ReadPcdFile("/nonexistent/x.pcd", &p).code() == StatusCode::kNotFound);
}

}  // namespace
}  // namespace fadelink::agents
