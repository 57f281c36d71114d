#include "fadelink/agents/render/image.h"

#include <png.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <memory>

#include "fadelink/agents/perception/bev_encoder.h"
#include "fadelink/core/file_io.h"
#include "render/font.h"

namespace fadelink::agents {

void RgbImage::Resize(int w, int h, uint8_t fill) {
  width = w;
  height = h;
  rgb.assign(static_cast<size_t>(w) * h * 3, fill);
}

void RgbImage::Set(int x, int y, uint8_t r, uint8_t g, uint8_t b) {
  if (x < 0 || y < 0 || x >= width || y >= height) return;
  uint8_t* p = at(x, y);
  p[0] = r;
  p[1] = g;
  p[2] = b;
}

Status WritePng(const std::string& path, const RgbImage& image) {
  // Through an AtomicFile: a reader never sees half a PNG, a failed write leaves none.
  FADELINK_ASSIGN_OR_RETURN(std::unique_ptr<core::AtomicFile> file, core::AtomicFile::Create(path));
  png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, nullptr, nullptr, nullptr);
  png_infop info = png ? png_create_info_struct(png) : nullptr;
  if (!png || !info) {
    png_destroy_write_struct(&png, &info);
    return Status(StatusCode::kInternal, "libpng could not allocate a writer for " + path);
  }
  if (setjmp(png_jmpbuf(png))) {
    png_destroy_write_struct(&png, &info);
    return Status(StatusCode::kIoError, "libpng failed writing " + path);
  }
  png_init_io(png, file->stream());
  png_set_IHDR(png, info, image.width, image.height, 8, PNG_COLOR_TYPE_RGB, PNG_INTERLACE_NONE,
               PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
  png_write_info(png, info);
  for (int y = 0; y < image.height; ++y)
    png_write_row(png, image.rgb.data() + static_cast<size_t>(y) * image.width * 3);
  png_write_end(png, nullptr);
  png_destroy_write_struct(&png, &info);
  return file->Commit();
}

void RenderBev(core::ConstTensorView f, RgbImage* out) {
  FADELINK_CHECK(f.channels() >= bev::kGeometric, "RenderBev needs the BevEncoder's channels");
  constexpr int kS = bev::kSub;
  const int hh = f.height(), ww = f.width();
  out->Resize(ww * kS, hh * kS, 16);
  for (int y = 0; y < hh; ++y)
    for (int x = 0; x < ww; ++x) {
      const bool seen = f.at(bev::kSeen, y, x) > 0.5f;
      const bool tall = f.at(bev::kLogTall, y, x) > 0.2f;
      for (int s = 0; s < kS * kS; ++s) {
        const int px = x * kS + s % kS;
        const int py = (hh * kS - 1) - (y * kS + s / kS);  // y up
        uint8_t* p = out->at(px, py);
        const float occ = f.at(bev::kOccupancy + s, y, x);
        if (occ > 0.35f) {
          const float h = std::clamp(f.at(bev::kSubHeight + s, y, x), 0.0f, 1.0f);
          const uint8_t v = static_cast<uint8_t>(120 + 135 * h);
          if (tall) {  // buildings in brown
            p[0] = 150;
            p[1] = 110;
            p[2] = 80;
          } else {
            p[0] = v;
            p[1] = v;
            p[2] = 60;
          }
        } else if (f.at(bev::kSubGround + s, y, x) > 0.35f) {
          p[0] = 40;
          p[1] = 48;
          p[2] = 80;
        } else if (seen) {
          p[0] = 32;
          p[1] = 32;
          p[2] = 40;
        }
      }
    }
}

void RenderHeat(core::ConstTensorView plane, RgbImage* out) {
  constexpr int kS = bev::kSub;
  const int hh = plane.height(), ww = plane.width();
  out->Resize(ww * kS, hh * kS, 0);
  for (int y = 0; y < hh; ++y)
    for (int x = 0; x < ww; ++x) {
      // Three linear ramps (red, then green, then blue) over thirds of [0, 1].
      const float v = std::clamp(plane.at(0, y, x), 0.0f, 1.0f) * 3.0f;
      const auto ramp = [v](float from) {
        return static_cast<uint8_t>(255.0f * std::clamp(v - from, 0.0f, 1.0f));
      };
      const uint8_t r = ramp(0), g = ramp(1), b = ramp(2);
      for (int s = 0; s < kS * kS; ++s)
        out->Set(x * kS + s % kS, (hh * kS - 1) - (y * kS + s / kS), r, g, b);
    }
}

void TintCells(core::ConstTensorView mask, const uint8_t rgb[3], float alpha, RgbImage* image) {
  constexpr int kS = bev::kSub;
  const int hh = mask.height(), ww = mask.width();
  for (int y = 0; y < hh; ++y)
    for (int x = 0; x < ww; ++x) {
      if (mask.at(0, y, x) <= 0) continue;
      for (int s = 0; s < kS * kS; ++s) {
        const int px = x * kS + s % kS, py = (hh * kS - 1) - (y * kS + s / kS);
        if (px >= image->width || py < 0) continue;
        uint8_t* p = image->at(px, py);
        for (int c = 0; c < 3; ++c)
          p[c] = static_cast<uint8_t>((1 - alpha) * p[c] + alpha * rgb[c]);
      }
    }
}

void DrawBoxes(const core::BevGrid& grid, std::span<const core::Box3d> boxes, const uint8_t rgb[3],
               RgbImage* image) {
  const float px_per_m = bev::kSub / grid.cell_size();
  for (const core::Box3d& b : boxes) {
    const auto corners = core::BevCorners(b);
    for (int i = 0; i < 4; ++i) {
      const auto& a = corners[i];
      const auto& c = corners[(i + 1) % 4];
      const double len = std::hypot(c[0] - a[0], c[1] - a[1]) * px_per_m;
      const int steps = std::max(2, static_cast<int>(len * 2));
      for (int t = 0; t <= steps; ++t) {
        const double x = a[0] + (c[0] - a[0]) * t / steps, y = a[1] + (c[1] - a[1]) * t / steps;
        const int px = static_cast<int>(std::floor((x - grid.x_min) * px_per_m));
        const int py =
            image->height - 1 - static_cast<int>(std::floor((y - grid.y_min) * px_per_m));
        image->Set(px, py, rgb[0], rgb[1], rgb[2]);
      }
    }
  }
}

int DrawText(int x, int y, std::string_view text, const uint8_t rgb[3], int scale,
             RgbImage* image) {
  for (char c : text) {
    if (const auto* rows = font::Find(c)) {
      for (int r = 0; r < font::kHeight; ++r)
        for (int b = 0; b < font::kWidth; ++b) {
          if (!((*rows)[r] & (0x10 >> b))) continue;
          for (int dy = 0; dy < scale; ++dy)
            for (int dx = 0; dx < scale; ++dx)
              image->Set(x + b * scale + dx, y + r * scale + dy, rgb[0], rgb[1], rgb[2]);
        }
    }
    x += font::kAdvance * scale;
  }
  return x;
}

namespace {

constexpr uint8_t kWhite[3] = {255, 255, 255};
constexpr int kTextScale = 2;
constexpr int kStrip = font::kHeight * kTextScale + 8;  // a title or legend strip's height

// `image` grown by `strip` rows of `fill` above (top) or below it.
void Extend(int strip, bool top, uint8_t fill, RgbImage* image) {
  RgbImage grown;
  grown.Resize(image->width, image->height + strip, fill);
  const int y0 = top ? strip : 0;
  std::copy(image->rgb.begin(), image->rgb.end(), grown.at(0, y0));
  *image = std::move(grown);
}

}  // namespace

void AddTitle(std::string_view title, RgbImage* image) {
  Extend(kStrip, /*top=*/true, 48, image);
  DrawText(6, 4, title, kWhite, kTextScale, image);
}

void DrawScaleBar(const core::BevGrid& grid, double metres, RgbImage* image) {
  const int len = static_cast<int>(std::lround(metres * bev::kSub / grid.cell_size()));
  const int x0 = 8, y0 = image->height - 10;
  for (int x = x0; x < x0 + len; ++x)
    for (int t = 0; t < 3; ++t) image->Set(x, y0 + t, 255, 255, 255);
  for (int t = -4; t < 3; ++t) {  // end ticks
    image->Set(x0, y0 + t, 255, 255, 255);
    image->Set(x0 + len - 1, y0 + t, 255, 255, 255);
  }
  char label[32];
  std::snprintf(label, sizeof(label), "%g M", metres);
  DrawText(x0 + len + 6, y0 - 5, label, kWhite, 1, image);
}

void AddLegend(std::span<const LegendEntry> entries, RgbImage* image) {
  Extend(kStrip, /*top=*/false, 48, image);
  int x = 6;
  const int y = image->height - kStrip + 4;
  for (const LegendEntry& e : entries) {
    for (int dy = 0; dy < font::kHeight * kTextScale; ++dy)
      for (int dx = 0; dx < 14; ++dx) image->Set(x + dx, y + dy, e.rgb[0], e.rgb[1], e.rgb[2]);
    x = DrawText(x + 20, y, e.label, kWhite, kTextScale, image) + 18;
  }
}

void StackVertically(std::span<const RgbImage> panels, int gap, RgbImage* out) {
  int w = 0, h = 0;
  for (const RgbImage& p : panels) {
    w = std::max(w, p.width);
    h += p.height;
  }
  if (!panels.empty()) h += gap * (static_cast<int>(panels.size()) - 1);
  out->Resize(w, h, 255);
  int y0 = 0;
  for (const RgbImage& p : panels) {
    for (int y = 0; y < p.height; ++y)
      std::copy(p.rgb.begin() + static_cast<size_t>(y) * p.width * 3,
                p.rgb.begin() + static_cast<size_t>(y + 1) * p.width * 3, out->at(0, y0 + y));
    y0 += p.height + gap;
  }
}

}  // namespace fadelink::agents
