#include "holdsite/vision/graspability.hpp"

#include <algorithm>
#include <cstddef>
#include <stdexcept>
#include <string>
#include <vector>

namespace holdsite {
namespace {

// A run of a mask: row dy, columns x0..x1 (inclusive), offsets from the mask's centre.
struct Run {
  int dy, x0, x1;
};

std::vector<Run> runs_of(const std::uint8_t* m, int size, long* pixels) {
  const int r = size / 2;
  std::vector<Run> out;
  *pixels = 0;
  for (int y = 0; y < size; ++y) {
    int x = 0;
    while (x < size) {
      if (!m[y * size + x]) {
        ++x;
        continue;
      }
      const int x0 = x;
      while (x < size && m[y * size + x]) ++x;
      out.push_back({y - r, x0 - r, x - 1 - r});
      *pixels += x - x0;
    }
  }
  return out;
}

// acc[y][x] += the map's sum over every run of the mask centred on (y, x); `prefix` holds the
// padded map's row prefix sums (stride pw + 1), the frame's pixel (y, x) at (y + r, x + r).
void sum_runs(const std::vector<Run>& runs, const std::int32_t* prefix, int pw, int r, int h, int w, std::int32_t* acc) {
  const std::size_t stride = static_cast<std::size_t>(pw) + 1;
  for (const Run& run : runs) {
    for (int y = 0; y < h; ++y) {
      const std::int32_t* row = prefix + static_cast<std::size_t>(y + r + run.dy) * stride;
      const std::int32_t* hi = row + r + run.x1 + 1;
      const std::int32_t* lo = row + r + run.x0;
      std::int32_t* a = acc + static_cast<std::size_t>(y) * static_cast<std::size_t>(w);
      for (int x = 0; x < w; ++x) a[x] += hi[x] - lo[x];
    }
  }
}

// Separable smoothing of one h × w map by `k` (size 2 kr + 1), zero beyond the frame.
void smooth(const float* in, int h, int w, const double* k, int kr, float* tmp, float* out) {
  for (int y = 0; y < h; ++y) {
    const float* row = in + static_cast<std::size_t>(y) * static_cast<std::size_t>(w);
    float* t = tmp + static_cast<std::size_t>(y) * static_cast<std::size_t>(w);
    for (int x = 0; x < w; ++x) {
      double s = 0;
      const int a = std::max(-kr, -x), b = std::min(kr, w - 1 - x);
      for (int d = a; d <= b; ++d) s += k[d + kr] * row[x + d];
      t[x] = static_cast<float>(s);
    }
  }
  std::fill(out, out + static_cast<std::size_t>(h) * static_cast<std::size_t>(w), 0.0f);
  for (int y = 0; y < h; ++y) {
    float* o = out + static_cast<std::size_t>(y) * static_cast<std::size_t>(w);
    const int a = std::max(-kr, -y), b = std::min(kr, h - 1 - y);
    for (int d = a; d <= b; ++d) {
      const float kd = static_cast<float>(k[d + kr]);
      const float* t = tmp + static_cast<std::size_t>(y + d) * static_cast<std::size_t>(w);
      for (int x = 0; x < w; ++x) o[x] += kd * t[x];
    }
  }
}

}  // namespace

void graspability_maps(const GraspabilityInput& in, float* out) {
  if (in.height < 1 || in.width < 1 || !in.heights)
    throw std::invalid_argument("graspability_maps: heights must be a non-empty 2-D map");
  if (in.num_levels < 0 || (in.num_levels > 0 && !in.levels))
    throw std::invalid_argument("graspability_maps: levels missing");
  if (in.num_angles < 1 || in.mask_size < 1 || in.mask_size % 2 == 0 || !in.contact || !in.collision)
    throw std::invalid_argument("graspability_maps: masks must be num_angles >= 1 odd squares, got size " +
                                std::to_string(in.mask_size));
  if (in.kernel_size < 1 || in.kernel_size % 2 == 0 || !in.kernel)
    throw std::invalid_argument("graspability_maps: the smoothing kernel must have an odd size >= 1, got " +
                                std::to_string(in.kernel_size));
  const int h = in.height, w = in.width, r = in.mask_size / 2, kr = in.kernel_size / 2;
  const std::size_t msz = static_cast<std::size_t>(in.mask_size) * static_cast<std::size_t>(in.mask_size);
  std::vector<std::vector<Run>> contact_runs, collision_runs;
  std::vector<float> n_contact, n_collision;
  for (int a = 0; a < in.num_angles; ++a) {
    long nc = 0, nt = 0;
    contact_runs.push_back(runs_of(in.contact + static_cast<std::size_t>(a) * msz, in.mask_size, &nc));
    collision_runs.push_back(runs_of(in.collision + static_cast<std::size_t>(a) * msz, in.mask_size, &nt));
    if (nc == 0 || nt == 0)
      throw std::invalid_argument("graspability_maps: mask " + std::to_string(a) + " has no contact or no collision pixel");
    n_contact.push_back(static_cast<float>(nc));
    n_collision.push_back(static_cast<float>(nt));
  }
  const int ph = h + 2 * r, pw = w + 2 * r;
  const std::size_t stride = static_cast<std::size_t>(pw) + 1, npx = static_cast<std::size_t>(h) * static_cast<std::size_t>(w);
  std::vector<std::int32_t> pc(static_cast<std::size_t>(ph) * stride), pt(pc.size()), acc_c(npx), acc_t(npx);
  std::vector<float> raw(npx), tmp(npx);
  for (int l = 0; l < in.num_levels; ++l) {
    const double level = in.levels[l], collide_above = level - in.insertion;
    for (int py = 0; py < ph; ++py) {
      const int y = py - r;
      std::int32_t* c = &pc[static_cast<std::size_t>(py) * stride];
      std::int32_t* t = &pt[static_cast<std::size_t>(py) * stride];
      c[0] = t[0] = 0;
      for (int px = 0; px < pw; ++px) {
        const int x = px - r;
        const bool inside = y >= 0 && y < h && x >= 0 && x < w;
        const double v = inside ? in.heights[static_cast<std::size_t>(y) * static_cast<std::size_t>(w) + static_cast<std::size_t>(x)] : 0.0;
        c[px + 1] = c[px] + (inside && v >= level ? 1 : 0);
        t[px + 1] = t[px] + (!inside || v > collide_above ? 1 : 0);
      }
    }
    for (int a = 0; a < in.num_angles; ++a) {
      std::fill(acc_c.begin(), acc_c.end(), 0);
      std::fill(acc_t.begin(), acc_t.end(), 0);
      sum_runs(contact_runs[static_cast<std::size_t>(a)], pc.data(), pw, r, h, w, acc_c.data());
      sum_runs(collision_runs[static_cast<std::size_t>(a)], pt.data(), pw, r, h, w, acc_t.data());
      const float inv_c = 1.0f / n_contact[static_cast<std::size_t>(a)], inv_t = 1.0f / n_collision[static_cast<std::size_t>(a)];
      for (std::size_t i = 0; i < npx; ++i)
        raw[i] = static_cast<float>(acc_c[i]) * inv_c * (1.0f - static_cast<float>(acc_t[i]) * inv_t);
      float* o = out + (static_cast<std::size_t>(l) * static_cast<std::size_t>(in.num_angles) + static_cast<std::size_t>(a)) * npx;
      if (kr == 0)
        std::copy(raw.begin(), raw.end(), o);
      else
        smooth(raw.data(), h, w, in.kernel, kr, tmp.data(), o);
    }
  }
}

}  // namespace holdsite
