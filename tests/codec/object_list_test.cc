// Object lists (late fusion): round trip within the documented quantisation, ordering and the
// byte budget, determinism, every malformed case with its code, and a mutation loop.
#include "fadelink/codec/object_list.h"

#include <catch2/catch.hpp>
#include <cmath>

#include "codec_internal.h"
#include "test_util.h"

namespace fadelink::codec {
namespace {

SenderMeta Meta() {
  SenderMeta m;
  m.sender = 7;
  m.sequence = 42;
  m.stamp_ns = 1'700'000'000'123'456'789;
  m.pose[3] = 12.5f;
  m.pose[7] = -3.25f;
  m.pose[11] = 1.7f;
  return m;
}

std::vector<core::Box3d> Boxes(int n, uint64_t seed = 3) { return testing::RandomBoxes(n, seed); }

double AngleDiff(double a, double b) { return std::fabs(std::remainder(a - b, 2 * M_PI)); }

void Reseal(std::vector<uint8_t>* m) {
  const size_t n = m->size() - kPayloadChecksumSize;
  internal::Put<uint64_t>(m->data() + n, internal::Checksum(m->data(), n));
}

TEST_CASE("object list round trip within cm / 1e-4 rad / 1/255, highest score first", "[codec]") {
  const auto boxes = Boxes(40);
  std::vector<ObjectClass> classes(boxes.size());
  for (size_t i = 0; i < classes.size(); ++i) classes[i] = static_cast<ObjectClass>(i % 6);
  std::vector<uint8_t> bytes;
  ObjectListStats st;
  REQUIRE(EncodeObjectList(boxes, classes, Meta(), {}, &bytes, &st).ok());
  CHECK(bytes.size() == 80 + 16 * 40);
  CHECK(st.sent == 40);
  CHECK(st.bytes == bytes.size());
  CHECK_FALSE(st.budget_limited);
  CHECK(PayloadKindOf(bytes) == PayloadKind::kObjectList);

  ObjectListMessage msg;
  REQUIRE(DecodeObjectList(bytes, &msg).ok());
  CHECK(msg.meta.sender == 7);
  CHECK(msg.meta.sequence == 42);
  CHECK(msg.meta.stamp_ns == 1'700'000'000'123'456'789);
  CHECK(msg.meta.pose == Meta().pose);
  REQUIRE(msg.boxes.size() == 40);
  std::vector<bool> matched(boxes.size(), false);
  for (size_t j = 0; j < msg.boxes.size(); ++j) {
    if (j > 0) CHECK(msg.boxes[j].score <= msg.boxes[j - 1].score);
    // Find the input box (positions are unique at cm resolution in this data).
    size_t best = 0;
    double best_d = 1e9;
    for (size_t i = 0; i < boxes.size(); ++i) {
      const double d = std::hypot(boxes[i].x - msg.boxes[j].x, boxes[i].y - msg.boxes[j].y);
      if (d < best_d) best_d = d, best = i;
    }
    const core::Box3d& a = boxes[best];
    const core::Box3d& b = msg.boxes[j];
    CHECK_FALSE(matched[best]);
    matched[best] = true;
    CHECK(std::fabs(a.x - b.x) <= 0.005f + 1e-4f);
    CHECK(std::fabs(a.y - b.y) <= 0.005f + 1e-4f);
    CHECK(std::fabs(a.z - b.z) <= 0.005f + 1e-4f);
    CHECK(std::fabs(a.l - b.l) <= 0.005f + 1e-4f);
    CHECK(std::fabs(a.w - b.w) <= 0.005f + 1e-4f);
    CHECK(std::fabs(a.h - b.h) <= 0.005f + 1e-4f);
    CHECK(AngleDiff(a.yaw, b.yaw) <= 0.5e-4 + 1e-6);
    CHECK(std::fabs(b.yaw) <= M_PI + 1e-4);
    CHECK(std::fabs(a.score - b.score) <= 0.5f / 255 + 1e-6f);
    CHECK(msg.classes[j] == classes[best]);
  }
  // Same input, same bytes.
  std::vector<uint8_t> again;
  REQUIRE(EncodeObjectList(boxes, classes, Meta(), {}, &again).ok());
  CHECK(again == bytes);
}

TEST_CASE("object list keeps the best boxes that fit the byte budget and drops low scores",
          "[codec]") {
  const auto boxes = Boxes(30);
  std::vector<uint8_t> bytes;
  ObjectListStats st;
  ObjectListOptions o;
  o.byte_budget = 80 + 16 * 10 + 15;  // room for 10 objects, not 11
  REQUIRE(EncodeObjectList(boxes, {}, Meta(), o, &bytes, &st).ok());
  CHECK(bytes.size() == 80 + 16 * 10);
  CHECK(st.budget_limited);
  CHECK(st.candidates == 30);
  ObjectListMessage msg;
  REQUIRE(DecodeObjectList(bytes, &msg).ok());
  std::vector<float> scores;
  for (const auto& b : boxes) scores.push_back(b.score);
  std::sort(scores.rbegin(), scores.rend());
  for (int j = 0; j < 10; ++j)
    CHECK(std::fabs(msg.boxes[j].score - scores[j]) <= 0.5f / 255 + 1e-6f);
  for (auto c : msg.classes) CHECK(c == ObjectClass::kUnknown);

  o.byte_budget = 0;
  o.min_score = 0.5f;
  REQUIRE(EncodeObjectList(boxes, {}, Meta(), o, &bytes, &st).ok());
  const auto expected =
      std::count_if(boxes.begin(), boxes.end(), [](auto& b) { return b.score >= 0.5f; });
  CHECK(st.sent == static_cast<size_t>(expected));
  CHECK(bytes.size() == 80 + 16 * static_cast<size_t>(expected));

  // The empty list is a valid 80-byte message.
  REQUIRE(EncodeObjectList({}, {}, Meta(), {}, &bytes).ok());
  CHECK(bytes.size() == kObjectListFixedBytes);
  REQUIRE(DecodeObjectList(bytes, &msg).ok());
  CHECK(msg.boxes.empty());
}

TEST_CASE("object list encoder rejects bad input with specific codes", "[codec]") {
  std::vector<uint8_t> bytes;
  auto boxes = Boxes(3);
  ObjectListOptions o;
  o.byte_budget = 79;
  CHECK(EncodeObjectList(boxes, {}, Meta(), o, &bytes).code() == StatusCode::kResourceExhausted);
  std::vector<ObjectClass> two(2);
  CHECK(EncodeObjectList(boxes, two, Meta(), {}, &bytes).code() == StatusCode::kInvalidArgument);
  std::vector<ObjectClass> bad_class(3, static_cast<ObjectClass>(9));
  CHECK(EncodeObjectList(boxes, bad_class, Meta(), {}, &bytes).code() ==
        StatusCode::kInvalidArgument);
  auto b = boxes;
  b[1].yaw = NAN;
  CHECK(EncodeObjectList(b, {}, Meta(), {}, &bytes).code() == StatusCode::kInvalidArgument);
  b = boxes;
  b[2].score = 1.5f;
  CHECK(EncodeObjectList(b, {}, Meta(), {}, &bytes).code() == StatusCode::kInvalidArgument);
  b = boxes;
  b[0].w = 0.0f;
  CHECK(EncodeObjectList(b, {}, Meta(), {}, &bytes).code() == StatusCode::kInvalidArgument);
  b = boxes;
  b[0].x = 400.0f;
  const Status far = EncodeObjectList(b, {}, Meta(), {}, &bytes);
  CHECK(far.code() == StatusCode::kOutOfRange);
  CHECK(far.message().find("box 0") != std::string::npos);
  b = boxes;
  b[0].l = 700.0f;
  CHECK(EncodeObjectList(b, {}, Meta(), {}, &bytes).code() == StatusCode::kOutOfRange);
  SenderMeta m = Meta();
  m.pose[15] = 2.0f;
  CHECK(EncodeObjectList(boxes, {}, m, {}, &bytes).code() == StatusCode::kInvalidArgument);
}

TEST_CASE("object list decoder returns the documented code for each malformed case", "[codec]") {
  std::vector<uint8_t> good;
  REQUIRE(EncodeObjectList(Boxes(4), {}, Meta(), {}, &good).ok());
  ObjectListMessage msg;
  auto code = [&](std::vector<uint8_t> m) { return DecodeObjectList(m, &msg).code(); };

  CHECK(code({}) == StatusCode::kTruncated);
  CHECK(code({'F', 'L'}) == StatusCode::kTruncated);
  CHECK(code({'F', 'L', 'N', 'K', 1}) == StatusCode::kBadMagic);
  CHECK(code({'X'}) == StatusCode::kBadMagic);
  auto m = good;
  m.resize(60);
  CHECK(code(m) == StatusCode::kTruncated);
  m = good;
  m[4] = 2;
  CHECK(code(m) == StatusCode::kUnsupportedVersion);
  m = good;
  m[5] = 1;
  CHECK(code(m) == StatusCode::kCorrupt);
  m = good;
  internal::Put<float>(m.data() + 24 + 4 * 5, NAN);
  CHECK(code(m) == StatusCode::kCorrupt);
  m = good;
  m.pop_back();
  CHECK(code(m) == StatusCode::kTruncated);
  m = good;
  m.push_back(0);
  CHECK(code(m) == StatusCode::kCorrupt);
  m = good;
  internal::Put<uint16_t>(m.data() + 6, 5);  // claims one more object
  CHECK(code(m) == StatusCode::kTruncated);
  m = good;
  m[80] ^= 1;  // an object byte, checksum not resealed
  CHECK(code(m) == StatusCode::kChecksumMismatch);
  m = good;
  internal::Put<uint16_t>(m.data() + 72 + 16 + 8, 0);  // object 1 w = 0
  Reseal(&m);
  CHECK(code(m) == StatusCode::kCorrupt);
  m = good;
  internal::Put<int16_t>(m.data() + 72 + 12, 31417);
  Reseal(&m);
  CHECK(code(m) == StatusCode::kOutOfRange);
  m = good;
  m[72 + 16 * 3 + 15] = 6;  // class
  Reseal(&m);
  CHECK(code(m) == StatusCode::kCorrupt);
  m = good;
  m[72 + 16 * 3 + 14] = 255;  // last object scores above the one before
  Reseal(&m);
  CHECK(code(m) == StatusCode::kCorrupt);
  // Peek sees the count without the checksum.
  m = good;
  m[80] ^= 1;
  size_t n = 0;
  CHECK(PeekObjectList(m, &n).ok());
  CHECK(n == 4);
}

TEST_CASE("object list decoder survives a mutation loop", "[codec]") {
  std::vector<std::vector<uint8_t>> corpus(3);
  REQUIRE(EncodeObjectList({}, {}, Meta(), {}, &corpus[0]).ok());
  REQUIRE(EncodeObjectList(Boxes(5, 9), {}, Meta(), {}, &corpus[1]).ok());
  std::vector<ObjectClass> classes(20, ObjectClass::kTruck);
  REQUIRE(EncodeObjectList(Boxes(20, 11), classes, Meta(), {}, &corpus[2]).ok());
  testing::Lcg rng(2026);
  ObjectListMessage msg;
  int accepted = 0, rejected = 0;
  for (int iter = 0; iter < 4000; ++iter) {
    std::vector<uint8_t> m = corpus[rng.Next() % corpus.size()];
    for (int op = 1 + rng.Next() % 3; op > 0; --op) {
      if (rng.Next() % 5 == 0 && m.size() >= 8) {  // the object count
        internal::Put<uint16_t>(m.data() + 6, rng.Next() % 2 ? 0xffff : rng.Next() % 40);
      } else {
        testing::MutateOnce(rng, kObjectListFixedBytes, &m);
      }
    }
    if (m.size() >= kObjectListFixedBytes && rng.Next() % 2) Reseal(&m);
    const Status s = DecodeObjectList(m, &msg);
    if (!s.ok()) {
      CHECK(s.code() != StatusCode::kOk);
      CHECK_FALSE(s.message().empty());
      ++rejected;
      continue;
    }
    ++accepted;
    REQUIRE(m.size() == kObjectListFixedBytes + kObjectBytes * msg.boxes.size());
    for (size_t j = 0; j < msg.boxes.size(); ++j) {
      const auto& b = msg.boxes[j];
      REQUIRE(b.l > 0);
      REQUIRE(b.w > 0);
      REQUIRE(b.h > 0);
      REQUIRE(std::fabs(b.yaw) <= M_PI + 1e-3);
      REQUIRE(b.score >= 0);
      REQUIRE(b.score <= 1);
      if (j > 0) REQUIRE(b.score <= msg.boxes[j - 1].score);
    }
  }
  CHECK(accepted > 0);
  CHECK(rejected > 2000);
}

}  // namespace
}  // namespace fadelink::codec
