// The overhead cameras: orthographic ray casting of the geoms, analytic per primitive. Each
// primitive is tested only against the pixels its projected bounding box covers (a z-buffer
// pass), which keeps a 128² frame of a full bin to about a millisecond.
//
// Image model (paper Eqs. 11-12): I = 255·gain·L(u,v)·c·cos^k(a)·exp(-3 d / c_w), with c the
// surface's reflectance, a the angle between its normal and the optical axis, d the depth below
// the top of the pile along the axis and L a slow illumination variation; then a Gaussian
// defocus blur, Gaussian sensor noise and rounding to 8 bits.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <limits>
#include <string>

#include "cell_impl.hpp"
#include "holdsite/error.hpp"
#include "holdsite/units.hpp"

namespace holdsite::sim {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kCameraDistance = 1.0;  // m from the camera plane to the bin floor's centre, along the axis

// Calibration target: 7×7 dots at 40 mm pitch on a 400 mm white plate (wider than the field), 10 mm thick.
constexpr int kDots = 7;
constexpr double kPitch = 0.040, kDotR = 0.008, kPlateT = 0.01;

inline double dot3(const double a[3], const double b[3]) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }

// Local coordinates of a world point/direction.
inline void to_local(const Prim& p, const double w[3], double l[3], bool point) {
  double v[3] = {w[0], w[1], w[2]};
  if (point)
    for (int k = 0; k < 3; ++k) v[k] -= p.p[k];
  for (int k = 0; k < 3; ++k) l[k] = p.R[0 + k] * v[0] + p.R[3 + k] * v[1] + p.R[6 + k] * v[2];
}
inline void to_world_dir(const Prim& p, const double l[3], double w[3]) {
  for (int k = 0; k < 3; ++k) w[k] = p.R[3 * k] * l[0] + p.R[3 * k + 1] * l[1] + p.R[3 * k + 2] * l[2];
}

// Ray and infinite cylinder x² + y² = r² (local z axis), |z| <= h: nearest entering t.
bool hit_tube(const double o[3], const double d[3], double r, double h, double tmax, double& t, double n[3]) {
  const double a = d[0] * d[0] + d[1] * d[1];
  if (a < 1e-14) return false;
  const double b = o[0] * d[0] + o[1] * d[1];
  const double c = o[0] * o[0] + o[1] * o[1] - r * r;
  const double disc = b * b - a * c;
  if (disc < 0) return false;
  const double t0 = (-b - std::sqrt(disc)) / a;
  if (t0 <= 0 || t0 >= tmax) return false;
  const double z = o[2] + t0 * d[2];
  if (std::abs(z) > h) return false;
  t = t0;
  n[0] = (o[0] + t0 * d[0]) / r;
  n[1] = (o[1] + t0 * d[1]) / r;
  n[2] = 0;
  return true;
}

bool hit_sphere(const double o[3], const double d[3], const double c[3], double r, double tmax, double& t, double n[3]) {
  const double oc[3] = {o[0] - c[0], o[1] - c[1], o[2] - c[2]};
  const double b = dot3(oc, d);
  const double q = dot3(oc, oc) - r * r;
  const double disc = b * b - q;
  if (disc < 0) return false;
  const double t0 = -b - std::sqrt(disc);
  if (t0 <= 0 || t0 >= tmax) return false;
  t = t0;
  for (int k = 0; k < 3; ++k) n[k] = (oc[k] + t0 * d[k]) / r;
  return true;
}

}  // namespace

Prim prim_of(const GeomRec& g) {
  Prim p;
  p.shape = g.shape;
  const dReal* pos = dGeomGetPosition(g.id);
  const dReal* R = dGeomGetRotation(g.id);  // 3×4 row-major
  for (int i = 0; i < 3; ++i) {
    p.p[i] = pos[i];
    for (int j = 0; j < 3; ++j) p.R[3 * i + j] = R[4 * i + j];
  }
  p.a = g.a, p.b = g.b, p.c = g.c;
  p.owner = g.owner;
  p.reflectance = g.reflectance;
  return p;
}

bool intersect(const Prim& pr, const double ow[3], const double dw[3], double tmax, double& t, double nw[3]) {
  double o[3], d[3], n[3] = {0, 0, 0};
  to_local(pr, ow, o, true);
  to_local(pr, dw, d, false);
  bool hit = false;
  double best = tmax;
  switch (pr.shape) {
    case Shape::Box: {
      const double h[3] = {pr.a, pr.b, pr.c};
      double tn = -kInf, tf = kInf;
      int axis = -1;
      double sign = 1;
      for (int k = 0; k < 3; ++k) {
        if (std::abs(d[k]) < 1e-15) {
          if (std::abs(o[k]) > h[k]) return false;
          continue;
        }
        double t1 = (-h[k] - o[k]) / d[k], t2 = (h[k] - o[k]) / d[k];
        double s = -1;
        if (t1 > t2) std::swap(t1, t2), s = 1;
        if (t1 > tn) tn = t1, axis = k, sign = s;
        tf = std::min(tf, t2);
        if (tn > tf) return false;
      }
      if (axis < 0 || tn <= 0 || tn >= best) return false;
      best = tn;
      n[axis] = sign;
      hit = true;
      break;
    }
    case Shape::Capsule: {
      double tt, nn[3];
      if (hit_tube(o, d, pr.a, pr.b, best, tt, nn)) best = tt, hit = true, std::copy(nn, nn + 3, n);
      for (int e = -1; e <= 1; e += 2) {
        const double c[3] = {0, 0, e * pr.b};
        if (hit_sphere(o, d, c, pr.a, best, tt, nn)) best = tt, hit = true, std::copy(nn, nn + 3, n);
      }
      break;
    }
    case Shape::Cylinder: {
      double tt, nn[3];
      if (hit_tube(o, d, pr.a, pr.b, best, tt, nn)) best = tt, hit = true, std::copy(nn, nn + 3, n);
      if (std::abs(d[2]) > 1e-15)
        for (int e = -1; e <= 1; e += 2) {
          tt = (e * pr.b - o[2]) / d[2];
          if (tt <= 0 || tt >= best || d[2] * e > 0) continue;  // only the cap facing the ray
          const double x = o[0] + tt * d[0], y = o[1] + tt * d[1];
          if (x * x + y * y > pr.a * pr.a) continue;
          best = tt, hit = true, n[0] = 0, n[1] = 0, n[2] = e;
        }
      break;
    }
    case Shape::Sphere: {
      const double c[3] = {0, 0, 0};
      double tt, nn[3];
      if (hit_sphere(o, d, c, pr.a, best, tt, nn)) best = tt, hit = true, std::copy(nn, nn + 3, n);
      break;
    }
  }
  if (!hit) return false;
  t = best;
  to_world_dir(pr, n, nw);
  return true;
}

void Cell::Impl::setup_cameras() {
  // Near-vertical, slightly tilted and turned differently per bin, so that the controller's
  // two-plane calibration has something to find. Rows run towards -y: the image is the bin as
  // seen from above.
  const double tilt[2][2] = {{0.026, -0.012}, {-0.018, 0.021}};  // rad about x and y
  const double yaw[2] = {0.012, -0.008};
  for (int b = 0; b < 2; ++b) {
    Camera& c = cams[b];
    dMatrix3 Rx, Ry, Rz, T, R;
    dRFromAxisAndAngle(Rx, 1, 0, 0, tilt[b][0]);
    dRFromAxisAndAngle(Ry, 0, 1, 0, tilt[b][1]);
    dRFromAxisAndAngle(Rz, 0, 0, 1, yaw[b]);
    dMultiply0_333(T, Rx, Ry);
    dMultiply0_333(R, Rz, T);
    const double col[3][3] = {{1, 0, 0}, {0, -1, 0}, {0, 0, -1}};  // eu, ev, k before the tilt
    double* dst[3] = {c.eu, c.ev, c.k};
    for (int a = 0; a < 3; ++a)
      for (int i = 0; i < 3; ++i) dst[a][i] = R[4 * i] * col[a][0] + R[4 * i + 1] * col[a][1] + R[4 * i + 2] * col[a][2];
    // The image centre's ray passes through the floor centre; the camera plane 1 m above it.
    const double fc[3] = {bin_xy[b][0], bin_xy[b][1], kFloorZ};
    for (int i = 0; i < 3; ++i) c.origin[i] = fc[i] - c.k[i] * kCameraDistance;
    c.fov = cfg.camera.field;
    c.illum_dx = b == 0 ? 0.6 : -0.4;
    c.illum_dy = b == 0 ? 0.8 : 0.9;
  }
}

void Cell::Impl::gather(int bin, std::vector<Prim>& out) const {
  out.clear();
  for (const GeomRec& g : geoms)  // not the parts the conveyors took: parked below the floor, out of every view
    if (g.owner == kParked) continue;  // the tool changer's tool in its nest, outside every view
    else if (g.owner < 0 || parts[static_cast<std::size_t>(g.owner)].carried_off < 0) out.push_back(prim_of(g));
  if (target_height[bin] >= 0 || target_held[bin]) {
    Prim p;
    p.shape = Shape::Box;
    // The plate covers the camera's whole field whatever its size, so nothing behind it shows.
    const double side = plate_side(cams[bin].fov);
    p.a = side / 2, p.b = side / 2, p.c = kPlateT / 2;
    if (target_held[bin]) {
      // Where the hand actually is (the wrist's body, not the encoders): TCP + mount, turned with the hand.
      const dReal* bp = dBodyGetPosition(wrist);
      const dReal* R = dBodyGetRotation(wrist);
      for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) p.R[3 * i + j] = R[4 * i + j];
      const double local[3] = {kTargetMount[0], kTargetMount[1], kTargetMount[2] - cfg.hand.finger_length - palm_h / 2 - kPlateT / 2};
      for (int i = 0; i < 3; ++i) p.p[i] = bp[i] + R[4 * i] * local[0] + R[4 * i + 1] * local[1] + R[4 * i + 2] * local[2];
    } else {
      for (int i = 0; i < 3; ++i) p.R[4 * i] = 1;
      p.p[0] = bin_xy[bin][0];
      p.p[1] = bin_xy[bin][1];
      p.p[2] = kFloorZ + target_height[bin] - kPlateT / 2;
    }
    p.owner = kTarget;
    p.reflectance = 0.8;
    p.dots = true;
    out.push_back(p);
  }
}

// The z-buffer pass: for each pixel, nearest t, |cos| of the normal to the axis, reflectance and owner.
void Cell::Impl::raster(int bin, int n, std::vector<float>& tb, std::vector<float>& cosa, std::vector<float>& refl,
                        std::vector<int>& owner, std::vector<std::uint8_t>* layers) const {
  const Camera& c = cams[bin];
  const double s = c.fov / n;
  std::vector<Prim> prims;
  gather(bin, prims);
  const std::size_t N = static_cast<std::size_t>(n) * static_cast<std::size_t>(n);
  tb.assign(N, std::numeric_limits<float>::infinity());
  cosa.assign(N, 0.f);
  refl.assign(N, 0.f);
  owner.assign(N, kCellFloor);
  std::vector<int> last_part;
  if (layers) {
    layers->assign(N, 0);
    last_part.assign(N, -1);
  }
  // Ray for pixel (u, v): origin O + (u + 0.5 - n/2)·s·eu + (v + 0.5 - n/2)·s·ev, direction k.
  // Nearest primitives first: then a pixel whose z-buffer is already nearer than a primitive's
  // closest point needs no intersection test at all, and most of a pile is hidden.
  struct Item {
    double t_near;
    int u0, u1, v0, v1;
    const Prim* pr;
  };
  std::vector<Item> items;
  items.reserve(prims.size());
  for (const Prim& pr : prims) {
    // The cell floor and the receiving sites lie outside every bin camera's field.
    if (pr.owner == kCellFloor || pr.owner == kSite1 || pr.owner == kSite2) continue;
    // Projected bounding box: image coordinates of the 8 corners of the world AABB.
    double ext[3] = {0, 0, 0};
    for (int i = 0; i < 3; ++i) {
      const double* r = pr.R + 3 * i;
      switch (pr.shape) {
        case Shape::Box: ext[i] = std::abs(r[0]) * pr.a + std::abs(r[1]) * pr.b + std::abs(r[2]) * pr.c; break;
        case Shape::Capsule: ext[i] = std::abs(r[2]) * pr.b + pr.a; break;
        case Shape::Cylinder: ext[i] = std::abs(r[2]) * pr.b + pr.a * std::sqrt(std::max(0.0, 1 - r[2] * r[2])); break;
        case Shape::Sphere: ext[i] = pr.a; break;
      }
    }
    double umin = kInf, umax = -kInf, vmin = kInf, vmax = -kInf, tmin = kInf;
    for (int corner = 0; corner < 8; ++corner) {
      double q[3];
      for (int i = 0; i < 3; ++i) q[i] = pr.p[i] + ((corner >> i) & 1 ? ext[i] : -ext[i]) - c.origin[i];
      const double u = dot3(q, c.eu) / s + n / 2.0 - 0.5, v = dot3(q, c.ev) / s + n / 2.0 - 0.5;
      umin = std::min(umin, u), umax = std::max(umax, u), vmin = std::min(vmin, v), vmax = std::max(vmax, v);
      tmin = std::min(tmin, dot3(q, c.k));
    }
    const int u0 = std::max(0, static_cast<int>(std::floor(umin))), u1 = std::min(n - 1, static_cast<int>(std::ceil(umax)));
    const int v0 = std::max(0, static_cast<int>(std::floor(vmin))), v1 = std::min(n - 1, static_cast<int>(std::ceil(vmax)));
    if (u0 > u1 || v0 > v1) continue;
    items.push_back({tmin, u0, u1, v0, v1, &pr});
  }
  // The layer count needs every primitive of a part in a row, so it keeps the gathered order.
  if (!layers)
    std::stable_sort(items.begin(), items.end(), [](const Item& a, const Item& b) { return a.t_near < b.t_near; });
  for (const Item& it : items) {
    const Prim& pr = *it.pr;
    const int u0 = it.u0, u1 = it.u1, v0 = it.v0, v1 = it.v1;
    const float t_near = static_cast<float>(it.t_near);
    for (int v = v0; v <= v1; ++v)
      for (int u = u0; u <= u1; ++u) {
        const std::size_t i = static_cast<std::size_t>(v) * static_cast<std::size_t>(n) + static_cast<std::size_t>(u);
        if (!layers && tb[i] <= t_near) continue;
        double o[3];
        for (int k = 0; k < 3; ++k) o[k] = c.origin[k] + ((u + 0.5) - n / 2.0) * s * c.eu[k] + ((v + 0.5) - n / 2.0) * s * c.ev[k];
        double t, nn[3];
        const double tmax = layers ? 10.0 : static_cast<double>(tb[i]);
        if (!intersect(pr, o, c.k, tmax, t, nn)) continue;
        if (layers && pr.owner >= 0 && last_part[i] != pr.owner) {
          last_part[i] = pr.owner;
          if ((*layers)[i] < 255) ++(*layers)[i];
        }
        if (t >= tb[i]) continue;
        tb[i] = static_cast<float>(t);
        cosa[i] = static_cast<float>(std::abs(dot3(nn, c.k)));
        double r = pr.reflectance;
        if (pr.dots) {
          const double h[3] = {o[0] + t * c.k[0] - pr.p[0], o[1] + t * c.k[1] - pr.p[1], 0};
          const double gx = std::round(h[0] / kPitch), gy = std::round(h[1] / kPitch);
          if (std::abs(gx) <= kDots / 2 && std::abs(gy) <= kDots / 2 &&
              (h[0] - gx * kPitch) * (h[0] - gx * kPitch) + (h[1] - gy * kPitch) * (h[1] - gy * kPitch) <= kDotR * kDotR)
            r = 0.06;
        }
        if (pr.owner == (bin == 0 ? kBinA : kBinB) && cfg.marks[static_cast<std::size_t>(bin)].on) {
          const FloorMark& mk = cfg.marks[static_cast<std::size_t>(bin)];
          const double hx = o[0] + t * c.k[0] - bin_xy[bin][0] - mk.dx, hy = o[1] + t * c.k[1] - bin_xy[bin][1] - mk.dy;
          const double hz = o[2] + t * c.k[2];
          const double along = hx * std::cos(mk.angle) + hy * std::sin(mk.angle), across = -hx * std::sin(mk.angle) + hy * std::cos(mk.angle);
          if (std::abs(hz - kFloorZ) < 5e-4 && std::abs(along) <= mk.length / 2 && std::abs(across) <= mk.width / 2) r = mk.reflectance;
        }
        refl[i] = static_cast<float>(r);
        owner[i] = pr.owner;
      }
  }
}

namespace {
// Counter-based noise: the same (seed, bin, frame, pixel) always draws the same value, whatever
// else the process did in between.
inline std::uint64_t mix(std::uint64_t z) {
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}
inline double unit(std::uint64_t z) { return (static_cast<double>(mix(z) >> 11) + 0.5) * (1.0 / 9007199254740992.0); }

// 65536 standard normal samples (Box-Muller, fixed seed), drawn from by a per-pixel hash: the
// noise of a frame costs one hash and one load per pixel instead of a logarithm and a sine.
const std::vector<float>& gaussian_table() {
  static const std::vector<float> table = [] {
    std::vector<float> t(65536);
    for (std::size_t i = 0; i < t.size(); i += 2) {
      const double u1 = unit(0xA5A5A5A5ull + i), u2 = unit(0xA5A5A5A5ull + i + 1);
      const double r = std::sqrt(-2.0 * std::log(u1));
      t[i] = static_cast<float>(r * std::cos(2 * kPi * u2));
      t[i + 1] = static_cast<float>(r * std::sin(2 * kPi * u2));
    }
    return t;
  }();
  return table;
}
}  // namespace

namespace {
// The depth sensor (docs/sim.md, "Depth camera"): an active-stereo camera of the D415's class,
// its reference imager the bin camera and its second imager depth_baseline along +u. From the
// exact distances tb (m, +inf: no surface), the normals' cosines and the pixel pitch (m):
//   dropout (0) where the surface is steeper than depth_max_incidence, or hidden from the second
//   imager (its ray towards it passes behind a nearer surface: the occlusion shadow, to the -u
//   side of what stands up; that imager seen from the pixels as one oblique parallel view,
//   lateral shift b / z0 per unit of distance, z0 the camera's distance to the floor's centre);
//   else z + sigma(z) g, sigma(z) = z^2 s / (f b) (Intel's RMS error of stereo depth), g a seeded
//   standard normal, in counts of depth_mm_per_count mm (0 past the 16-bit range).
void depth_sensor(const CameraParams& cp, int n, double pitch, double z0, const std::vector<float>& tb,
                  const std::vector<float>& cosa, std::uint64_t key, const std::vector<float>& table,
                  std::vector<std::uint16_t>& out) {
  const std::size_t N = static_cast<std::size_t>(n) * static_cast<std::size_t>(n);
  out.assign(N, 0);
  const double cos_max = std::cos(cp.depth_max_incidence);
  const double per_px = pitch * z0 / cp.depth_baseline;  // m of distance the shadow ray climbs per pixel
  const double noise_k = cp.depth_subpixel / (cp.depth_focal_px * cp.depth_baseline);  // sigma = z^2 noise_k
  const double counts_per_m = 1000.0 / cp.depth_mm_per_count;
  constexpr double kTolerance = 1e-4;  // m: a surface this close to the shadow ray still sees the imager
  for (int v = 0; v < n; ++v) {
    double s = kInf;  // nearest distance of the shadow ray of pixel u at the pixels beyond it
    for (int u = n - 1; u >= 0; --u) {
      const std::size_t i = static_cast<std::size_t>(v) * static_cast<std::size_t>(n) + static_cast<std::size_t>(u);
      const double z = tb[i];
      const bool shadowed = z > s + kTolerance;
      s = std::min(s, z) + per_px;
      if (!std::isfinite(z) || shadowed || cosa[i] < cos_max) continue;
      const double g = table[static_cast<std::size_t>(mix(key + i) >> 48)];
      const double c = std::round((z + z * z * noise_k * g) * counts_per_m);
      if (c >= 1 && c <= 65535) out[i] = static_cast<std::uint16_t>(c);
    }
  }
}
}  // namespace

Frame Cell::render(int bin, int size) { return render(bin, size, false); }

Frame Cell::render(int bin, int size, bool sensor) {
  if (bin != 0 && bin != 1) throw ConfigError("bin must be 0 (A) or 1 (B), got " + std::to_string(bin));
  if (size == 0) size = impl_->cfg.camera.size;
  if (size < 16 || size > 4096) throw ConfigError("render: size must be in 16..4096, got " + std::to_string(size));
  std::lock_guard<std::recursive_mutex> lock(ode_lock());
  ensure_ode();
  Impl& m = *impl_;
  const CameraParams& cp = m.cfg.camera;
  const int n = size;
  const std::size_t N = static_cast<std::size_t>(n) * static_cast<std::size_t>(n);
  std::vector<float> tb, cosa, refl;
  std::vector<int> owner;
  m.raster(bin, n, tb, cosa, refl, owner, nullptr);
  // Top of the pile: the level above which lie 5 % of the visible part surface over the floor, so
  // that one part standing on end does not darken the whole layer below it (the floor when the
  // bin is empty). Over the floor only: a part leaning on a sloped wall lies beside the pile, not
  // on it, and shadows nothing on the floor (Eq. 12's d is the depth below the pile's top layer).
  double t_top = kInf, t_floor = kInf;
  std::vector<float> part_t;
  part_t.reserve(N);
  const double px = cp.field / n, half_floor = Impl::kFloor / 2;
  for (int v = 0; v < n; ++v)
    for (int u = 0; u < n; ++u) {
      const std::size_t i = static_cast<std::size_t>(v) * static_cast<std::size_t>(n) + static_cast<std::size_t>(u);
      const bool over_floor = std::abs((u + 0.5 - n / 2.0) * px) <= half_floor && std::abs((v + 0.5 - n / 2.0) * px) <= half_floor;
      if (owner[i] >= 0 && over_floor) part_t.push_back(tb[i]);
      if (owner[i] == (bin == 0 ? kBinA : kBinB) && over_floor) t_floor = std::min(t_floor, static_cast<double>(tb[i]));
    }
  if (!part_t.empty()) {
    auto nth = part_t.begin() + static_cast<std::ptrdiff_t>(part_t.size() / 20);
    std::nth_element(part_t.begin(), nth, part_t.end());
    t_top = *nth;
  }
  if (!std::isfinite(t_top)) t_top = std::isfinite(t_floor) ? t_floor : 1.0;
  const Camera& c = m.cams[bin];
  std::vector<float> img(N);
  for (int v = 0; v < n; ++v)
    for (int u = 0; u < n; ++u) {
      const std::size_t i = static_cast<std::size_t>(v) * static_cast<std::size_t>(n) + static_cast<std::size_t>(u);
      // The light's fall-off is the lighting's, over the cell: in units of the floor's half-side
      // (±1 at the floor's edges), whatever the camera's field.
      const double x = (u + 0.5 - n / 2.0) * px / half_floor, y = (v + 0.5 - n / 2.0) * px / half_floor;
      const double L = 1.0 - cp.illumination_variation * (0.5 * (x * x + y * y) + 0.25 * (c.illum_dx * x + c.illum_dy * y));
      if (!std::isfinite(tb[i])) {
        img[i] = 0.f;
        continue;
      }
      const double d = std::max(0.0, static_cast<double>(tb[i]) - t_top);
      const double ca = cosa[i];
      const double shade = cp.cos_exponent == 2.0 ? ca * ca : std::pow(ca, cp.cos_exponent);
      img[i] = static_cast<float>(255.0 * cp.gain * L * refl[i] * shade * std::exp(-3.0 * d / cp.c_w));
    }
  // Defocus: separable Gaussian, a property of the lens: blur_sigma px at 128 px over the floor
  // (0.36 m), so the same width on the floor whatever the image size and the field.
  const double sigma = cp.blur_sigma * (Impl::kFloor / 128.0) / (cp.field / n);  // = kBlurSigmaM / pitch by default
  if (sigma > 0.05) {
    const int r = std::max(1, static_cast<int>(std::ceil(3 * sigma)));
    std::vector<float> w(static_cast<std::size_t>(2 * r + 1));
    float sum = 0;
    for (int k = -r; k <= r; ++k) sum += w[static_cast<std::size_t>(k + r)] = static_cast<float>(std::exp(-0.5 * k * k / (sigma * sigma)));
    for (float& x : w) x /= sum;
    std::vector<float> tmp(N);
    for (int v = 0; v < n; ++v)
      for (int u = 0; u < n; ++u) {
        float acc = 0;
        for (int k = -r; k <= r; ++k) acc += w[static_cast<std::size_t>(k + r)] * img[static_cast<std::size_t>(v * n + std::clamp(u + k, 0, n - 1))];
        tmp[static_cast<std::size_t>(v * n + u)] = acc;
      }
    for (int v = 0; v < n; ++v)
      for (int u = 0; u < n; ++u) {
        float acc = 0;
        for (int k = -r; k <= r; ++k) acc += w[static_cast<std::size_t>(k + r)] * tmp[static_cast<std::size_t>(std::clamp(v + k, 0, n - 1) * n + u)];
        img[static_cast<std::size_t>(v * n + u)] = acc;
      }
  }
  Frame f;
  f.size = n;
  f.index = m.frames[bin]++;
  f.gray.resize(N);
  f.depth.resize(N);
  const std::uint64_t key = mix(m.cfg.seed * 0x9E3779B97F4A7C15ull ^ (static_cast<std::uint64_t>(bin) << 56) ^ (f.index << 20));
  if (cp.noise_sigma > 0) {
    const std::vector<float>& table = gaussian_table();
    const float sd = static_cast<float>(cp.noise_sigma);
    for (std::size_t i = 0; i < N; ++i) img[i] += sd * table[static_cast<std::size_t>(mix(key + i) >> 48)];
  }
  for (std::size_t i = 0; i < N; ++i) {
    f.gray[i] = static_cast<std::uint8_t>(std::clamp(std::lround(static_cast<double>(img[i])), 0L, 255L));
    f.depth[i] = tb[i];
  }
  if (sensor || cp.kind == CameraKind::Depth) {
    // Its own noise stream: the intensity image is the same with or without the depth sensor.
    depth_sensor(cp, n, c.fov / n, kCameraDistance, tb, cosa, mix(key ^ 0xD1B54A32D192ED03ull), gaussian_table(), f.depth_counts);
  }
  return f;
}

std::vector<std::uint8_t> Cell::layers(int bin, int size) const {
  if (bin != 0 && bin != 1) throw ConfigError("bin must be 0 (A) or 1 (B), got " + std::to_string(bin));
  if (size == 0) size = impl_->cfg.camera.size;
  if (size < 16 || size > 4096) throw ConfigError("layers: size must be in 16..4096, got " + std::to_string(size));
  std::lock_guard<std::recursive_mutex> lock(ode_lock());
  ensure_ode();
  std::vector<float> tb, cosa, refl;
  std::vector<int> owner;
  std::vector<std::uint8_t> out;
  impl_->raster(bin, size, tb, cosa, refl, owner, &out);
  return out;
}

void Cell::place_calibration_target(int bin, double height) {
  if (bin != 0 && bin != 1) throw ConfigError("bin must be 0 (A) or 1 (B), got " + std::to_string(bin));
  if (!std::isfinite(height) || height > 0.5)
    throw ConfigError("calibration target height must be finite and <= 0.5 m (negative removes it), got " + std::to_string(height));
  std::lock_guard<std::recursive_mutex> lock(ode_lock());
  impl_->target_height[bin] = height < 0 ? -1.0 : height;
}

void Cell::hold_calibration_target(int bin, bool hold) {
  if (bin != 0 && bin != 1) throw ConfigError("bin must be 0 (A) or 1 (B), got " + std::to_string(bin));
  std::lock_guard<std::recursive_mutex> lock(ode_lock());
  if (hold) {
    // The hand must stay beside the plate, out of the camera's view, or it would hide dots.
    const double side = Impl::plate_side(impl_->cams[bin].fov);
    const double reach = std::max(std::abs(Impl::kTargetMount[0]), std::abs(Impl::kTargetMount[1]));
    if (reach < side / 2 + 0.02)
      throw ConfigError("the held calibration target's " + std::to_string(side) + " m plate reaches the hand (mount " +
                        std::to_string(reach) + " m from its centre): the camera's field is too wide for this bracket");
  }
  impl_->target_held[bin] = hold;
}

std::array<double, 3> Cell::calibration_target_mount() {
  return {Impl::kTargetMount[0], Impl::kTargetMount[1], Impl::kTargetMount[2]};
}

std::string Cell::camera_fingerprint(int bin) const {
  if (bin != 0 && bin != 1) throw ConfigError("bin must be 0 (A) or 1 (B), got " + std::to_string(bin));
  // FNV-1a over the camera's pose and field, printed to 0.1 um / 0.1 urad: a camera moved or
  // turned by more than that (or set to another image size) is another camera.
  const Camera& c = impl_->cams[bin];
  std::string s = std::to_string(impl_->cfg.camera.size);
  char buf[48];
  for (const double* v : {c.origin, c.k, c.eu, c.ev})
    for (int i = 0; i < 3; ++i) {
      std::snprintf(buf, sizeof buf, " %.7f", v[i]);
      s += buf;
    }
  std::snprintf(buf, sizeof buf, " %.7f", c.fov);
  s += buf;
  // A depth camera is another camera (its calibration file is its own); an intensity camera's
  // fingerprint is what it always was.
  if (impl_->cfg.camera.kind == CameraKind::Depth) s += " depth";
  std::uint64_t h = 1469598103934665603ull;
  for (unsigned char ch : s) h = (h ^ ch) * 1099511628211ull;
  std::snprintf(buf, sizeof buf, "%016llx", static_cast<unsigned long long>(h));
  return buf;
}

std::vector<std::array<double, 3>> Cell::calibration_points(int bin) const {
  if (bin != 0 && bin != 1) throw ConfigError("bin must be 0 (A) or 1 (B), got " + std::to_string(bin));
  std::lock_guard<std::recursive_mutex> lock(ode_lock());
  std::vector<std::array<double, 3>> out;
  for (int b = bin; b == bin; ++b) {
    if (impl_->target_height[b] < 0) continue;
    for (int j = 0; j < kDots; ++j)
      for (int i = 0; i < kDots; ++i)
        out.push_back({impl_->bin_xy[b][0] + (i - kDots / 2) * kPitch, impl_->bin_xy[b][1] + (j - kDots / 2) * kPitch,
                       Impl::kFloorZ + impl_->target_height[b]});
  }
  return out;
}

}  // namespace holdsite::sim
