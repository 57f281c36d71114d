// RGB images of BEV maps for the demo's figures (the paper's Fig. 6): rendered at sub-cell
// resolution (one pixel per 0.4 m), x to the right, y up, written as PNG with libpng.
#pragma once

#include <array>
#include <cstdint>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "fadelink/core/bev_grid.h"
#include "fadelink/core/box.h"
#include "fadelink/core/status.h"
#include "fadelink/core/tensor.h"

namespace fadelink::agents {

struct RgbImage {
  int width = 0, height = 0;
  std::vector<uint8_t> rgb;  // row-major, 3 bytes per pixel, row 0 at the top
  void Resize(int w, int h, uint8_t fill = 0);
  uint8_t* at(int x, int y) { return rgb.data() + (static_cast<size_t>(y) * width + x) * 3; }
  void Set(int x, int y, uint8_t r, uint8_t g, uint8_t b);
};

// kIoError naming the path when the file cannot be written.
Status WritePng(const std::string& path, const RgbImage& image);

// One pixel per sub-cell: dark background, seen cells grey, ground evidence dim blue, occupied
// sub-cells bright by height (BevEncoder channel layout; needs >= 64 channels).
void RenderBev(core::ConstTensorView features, RgbImage* out);
// A 1 x H x W map in [0, 1] (a confidence) as a heat map at the same scale as RenderBev: black
// through red and yellow to white; values outside [0, 1] are clamped.
void RenderHeat(core::ConstTensorView plane, RgbImage* out);
// Tints the cells of `mask` (1 x H x W, > 0 where shared) with `rgb` over an existing render.
void TintCells(core::ConstTensorView mask, const uint8_t rgb[3], float alpha, RgbImage* image);
// Outlines boxes (sensor frame) on a render of `grid`.
void DrawBoxes(const core::BevGrid& grid, std::span<const core::Box3d> boxes, const uint8_t rgb[3],
               RgbImage* image);
// Text in a 5 x 7 bitmap font (upper case, digits, common punctuation; lower case drawn as
// upper case) with `scale` pixels per font pixel, top-left corner at (x, y), clipped to the
// image. Returns the x just after the text.
int DrawText(int x, int y, std::string_view text, const uint8_t rgb[3], int scale, RgbImage* image);
// Puts a strip with `title` (white on dark grey) above the image.
void AddTitle(std::string_view title, RgbImage* image);
// A white bar `metres` long at the bottom-left corner of a render of `grid`, labelled.
void DrawScaleBar(const core::BevGrid& grid, double metres, RgbImage* image);
// Appends a strip below the image with a colour swatch and label per entry.
struct LegendEntry {
  std::array<uint8_t, 3> rgb;
  std::string label;
};
void AddLegend(std::span<const LegendEntry> entries, RgbImage* image);
// Stacks panels vertically with `gap` pixels of white between them.
void StackVertically(std::span<const RgbImage> panels, int gap, RgbImage* out);

}  // namespace fadelink::agents
