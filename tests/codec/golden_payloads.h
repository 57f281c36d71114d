// The inputs of the golden object-list ("FLOB") and point-cloud ("FLPC") messages in
// tests/testdata/codec: make_golden.cc encodes them once, golden_test.cc re-encodes them and
// requires the committed bytes. Changing an input here changes a golden file: don't.
#pragma once

#include <string>
#include <vector>

#include "fadelink/codec/object_list.h"
#include "fadelink/codec/point_cloud.h"
#include "test_util.h"

namespace fadelink::codec::testing {

inline SenderMeta GoldenSenderMeta() {
  SenderMeta m;
  m.sender = 7;
  m.sequence = 42;
  m.stamp_ns = 1'700'000'000'123'456'789;
  m.pose = {0.f, -1.f, 0.f, 10.5f, 1.f, 0.f, 0.f, -3.25f, 0.f, 0.f, 1.f, 1.5f, 0.f, 0.f, 0.f, 1.f};
  return m;
}

struct GoldenObjectList {
  std::string file;
  std::vector<core::Box3d> boxes;
  std::vector<ObjectClass> classes;  // empty: all unknown
  SenderMeta meta = GoldenSenderMeta();
  ObjectListOptions options;
};

struct GoldenPointCloud {
  std::string file;
  std::vector<float> xyz;
  SenderMeta meta = GoldenSenderMeta();
  PointCloudOptions options;
};

inline std::vector<GoldenObjectList> GoldenObjectLists() {
  std::vector<GoldenObjectList> out;
  out.emplace_back().file = "v1_objects_empty.flob";
  {
    // Edge values: the largest centre and size, sizes below 1 cm (sent as 1 cm), yaw at and
    // beyond +-pi (float pi is just above pi, so it wraps to -31416), scores 0 and 1, equal
    // scores (input order kept), negative rounding, every class.
    using C = ObjectClass;
    GoldenObjectList g;
    g.file = "v1_objects_edge.flob";
    //            x        y        z        l        w       h      yaw          score
    g.boxes = {{327.67f, -327.67f, -1.234f, 655.35f, 1.6f, 1.5f, 3.14159265f, 1.0f},
               {-20.5f, 3.25f, 0.0f, 4.2f, 1.8f, 1.6f, -3.14159265f, 0.9f},
               {0.12f, -0.34f, 0.56f, 3.9f, 1.6f, 1.56f, 7.0f, 0.75f},
               {100.0f, 30.0f, -1.0f, 0.004f, 0.001f, 0.3f, -4.0f, 0.5f},
               {-300.0f, -30.0f, 2.5f, 1.7f, 0.6f, 1.7f, 0.0f, 0.0f},
               {1.0f, 2.0f, 3.0f, 2.0f, 0.8f, 1.75f, 1.5708f, 0.5f},
               {-1.0f, -2.0f, -3.0f, 12.0f, 2.5f, 3.5f, -1.5708f, 0.5f},
               {-0.006f, 0.004f, -327.67f, 5.0f, 2.0f, 2.0f, 0.00004f, 0.25f}};
    g.classes = {C::kCar,     C::kVan,     C::kTruck, C::kPedestrian,
                 C::kCyclist, C::kUnknown, C::kCar,   C::kVan};
    out.push_back(std::move(g));
  }
  {
    // Ten random boxes, a score floor and a budget of four objects; no classes.
    GoldenObjectList g;
    g.file = "v1_objects_budget.flob";
    g.boxes = RandomBoxes(10, 11);
    g.options.min_score = 0.2f;
    g.options.byte_budget = kObjectListFixedBytes + 4 * kObjectBytes;
    out.push_back(std::move(g));
  }
  return out;
}

inline std::vector<GoldenPointCloud> GoldenPointClouds() {
  std::vector<GoldenPointCloud> out;
  out.emplace_back().file = "v1_points_empty.flpc";
  // Edge values: the largest coordinates, rounding to 0 and to -1 cm, and two unsendable points
  // (400 m, and -327.68 m: i16 could hold it, the format's range stops at -327.67 m).
  GoldenPointCloud& edge = out.emplace_back();
  edge.file = "v1_points_edge.flpc";
  edge.xyz = {327.67f, -327.67f, 0.0f,      //
              0.004f,  -0.004f,  -0.006f,   //
              -1.234f, 5.678f,   -1.9f,     //
              400.0f,  0.0f,     0.0f,      //
              0.0f,    0.0f,     -327.68f,  //
              12.34f,  -6.78f,   0.5f};
  {
    // 120 points, 40 fit the budget: the 18 above z = -1 first, then 22 of the rest evenly.
    GoldenPointCloud& g = out.emplace_back();
    g.file = "v1_points_budget.flpc";
    g.xyz = RingCloud(120, 21, 60);
    g.options.byte_budget = kPointCloudFixedBytes + 40 * kPointBytes;
    g.options.priority_z = -1.0f;
  }
  {
    GoldenPointCloud& g = out.emplace_back();
    g.file = "v1_points_zstd.flpc";
    g.xyz = RingCloud(300, 22, 60);
    g.options.zstd_level = 3;
  }
  return out;
}

}  // namespace fadelink::codec::testing
