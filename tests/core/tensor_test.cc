#include "fadelink/core/tensor.h"

#include <catch2/catch.hpp>
#include <cstdint>

namespace fadelink::core {
namespace {

// Fills value = (c * H + y) * W + x so every check can name the index it expects.
void FillWithIndex(TensorView t) {
  for (int64_t i = 0; i < t.size(); ++i) t.data()[i] = static_cast<float>(i);
}

TEST_CASE("Shape3 counts cells and values", "[core][tensor]") {
  const Shape3 s{3, 4, 5};
  CHECK(s.cells() == 20);
  CHECK(s.size() == 60);
  CHECK(s == Shape3{3, 4, 5});
  CHECK_FALSE(s == Shape3{3, 5, 4});
  // 256 x 48 x 176 in int64 without overflow in the intermediate products.
  CHECK(Shape3{256, 48, 176}.size() == int64_t{256} * 48 * 176);
  CHECK(Shape3{70000, 70000, 1}.size() == int64_t{70000} * 70000);
}

TEST_CASE("Tensor is zero-filled and indexed (c * H + y) * W + x", "[core][tensor]") {
  Tensor t(3, 4, 5);
  CHECK(t.shape() == Shape3{3, 4, 5});
  CHECK(t.channels() == 3);
  CHECK(t.height() == 4);
  CHECK(t.width() == 5);
  CHECK(t.size() == 60);
  for (int64_t i = 0; i < t.size(); ++i) REQUIRE(t.data()[i] == 0.0f);
  FillWithIndex(t.view());
  for (int c = 0; c < 3; ++c)
    for (int y = 0; y < 4; ++y)
      for (int x = 0; x < 5; ++x) {
        const float expected = static_cast<float>((c * 4 + y) * 5 + x);
        REQUIRE(t.at(c, y, x) == expected);
        REQUIRE(static_cast<const Tensor&>(t).at(c, y, x) == expected);
        REQUIRE(t.view().at(c, y, x) == expected);
        REQUIRE(ConstTensorView(t).Index(c, y, x) == (c * 4 + y) * 5 + x);
      }
  CHECK(t.channel_data(2) == t.data() + 2 * 20);
  CHECK(static_cast<const Tensor&>(t).channel_data(1) == t.data() + 20);
  // Storage is Eigen-aligned so vectorised ops can use aligned loads on channel 0.
  CHECK(reinterpret_cast<uintptr_t>(t.data()) % 16 == 0);
}

TEST_CASE("matrix() is C x (H*W) and plane(c) is H x W over the same storage", "[core][tensor]") {
  Tensor t(3, 4, 5);
  FillWithIndex(t.view());
  const auto m = t.matrix();
  REQUIRE(m.rows() == 3);
  REQUIRE(m.cols() == 20);
  for (int c = 0; c < 3; ++c)
    for (int y = 0; y < 4; ++y)
      for (int x = 0; x < 5; ++x) {
        const float expected = static_cast<float>((c * 4 + y) * 5 + x);
        REQUIRE(m(c, y * 5 + x) == expected);
        const auto p = t.plane(c);
        REQUIRE(p.rows() == 4);
        REQUIRE(p.cols() == 5);
        REQUIRE(p(y, x) == expected);
      }
  CHECK(m.data() == t.data());
  CHECK(t.plane(1).data() == t.data() + 20);

  // Writes through the maps land in the tensor.
  t.matrix()(2, 7) = -1.0f;  // cell 7 = (y 1, x 2)
  CHECK(t.at(2, 1, 2) == -1.0f);
  t.plane(0)(3, 4) = -2.0f;
  CHECK(t.at(0, 3, 4) == -2.0f);
  // Eigen expressions work over the maps.
  Tensor ones(2, 2, 3);
  ones.matrix().setOnes();
  CHECK(ones.matrix().sum() == 12.0f);
  CHECK(ones.plane(1).rowwise().sum()(1) == 3.0f);
}

TEST_CASE("views borrow storage and mirror the tensor's maps", "[core][tensor]") {
  float storage[2 * 3 * 4];
  for (int i = 0; i < 24; ++i) storage[i] = static_cast<float>(i);
  TensorView v(storage, Shape3{2, 3, 4});
  CHECK(v.data() == storage);
  CHECK(v.size() == 24);
  CHECK(v.at(1, 2, 3) == 23.0f);
  CHECK(v.channel_data(1) == storage + 12);
  CHECK(v.matrix()(1, 5) == 17.0f);
  CHECK(v.plane(1)(1, 1) == 17.0f);
  v.at(0, 1, 1) = 100.0f;
  CHECK(storage[5] == 100.0f);
  v.matrix()(0, 0) = -3.0f;
  CHECK(storage[0] == -3.0f);

  const ConstTensorView cv = v;
  CHECK(cv.data() == storage);
  CHECK(cv.shape() == v.shape());
  CHECK(cv.at(1, 2, 3) == 23.0f);
  CHECK(cv.channel_data(1) == storage + 12);
  CHECK(cv.matrix()(1, 5) == 17.0f);
  CHECK(cv.plane(0)(1, 1) == 100.0f);
  CHECK(cv.channels() == 2);
  CHECK(cv.height() == 3);
  CHECK(cv.width() == 4);

  Tensor t(1, 2, 2);
  const ConstTensorView from_tensor = t;
  CHECK(from_tensor.data() == t.data());
  CHECK(from_tensor.shape() == t.shape());
  const ConstTensorView empty;
  CHECK(empty.data() == nullptr);
  CHECK(empty.size() == 0);
}

TEST_CASE("Resize keeps capacity and never reallocates when shrinking", "[core][tensor]") {
  Tensor t(4, 8, 8);
  const float* original = t.data();
  CHECK(t.capacity() == 256);
  t.Resize(Shape3{2, 4, 4});
  CHECK(t.shape() == Shape3{2, 4, 4});
  CHECK(t.size() == 32);
  CHECK(t.capacity() == 256);
  CHECK(t.data() == original);
  t.Resize(Shape3{4, 8, 8});  // back to the original size: still no allocation
  CHECK(t.data() == original);
  CHECK(t.capacity() == 256);
  t.Resize(Shape3{1, 1, 0});
  CHECK(t.size() == 0);
  CHECK(t.capacity() == 256);
  t.Resize(Shape3{5, 8, 8});  // grows
  CHECK(t.capacity() == 320);
  CHECK(t.size() == 320);

  // SetZero clears exactly the current shape.
  t.matrix().setConstant(7.0f);
  t.Resize(Shape3{1, 2, 2});
  t.SetZero();
  for (int i = 0; i < 4; ++i) CHECK(t.data()[i] == 0.0f);
  CHECK(t.data()[4] == 7.0f);

  const Tensor empty;
  CHECK(empty.size() == 0);
  CHECK(empty.capacity() == 0);
  CHECK(empty.shape() == Shape3{});
}

}  // namespace
}  // namespace fadelink::core
