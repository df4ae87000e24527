// ttvla-make-assets: generates the shipped asset set (objects, receptacles, table and overlay
// textures) procedurally from primitives and OpenCV drawing, and writes assets/catalog.yaml.
//
// Every asset is a plain OBJ mesh (positions, normals, texture coordinates) plus a PNG texture,
// so the files can be inspected, replaced and extended without this tool. The output is
// deterministic: fixed seeds, ttvla::Rng (platform independent) and fixed-precision text, so
// rerunning the tool reproduces the committed files byte for byte.
//
//   ttvla-make-assets --out assets/
//
// Mesh frame convention (the catalog's, see catalog.h): origin at the centre of the collision
// primitive, z up, the asset resting on the table at z = -half_extent_z.
#include <Eigen/Geometry>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iostream>
#include <map>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "ttvla/common/rng.h"
#include "ttvla/sim/catalog.h"
#include "ttvla/sim/renderer.h"

namespace fs = std::filesystem;
using ttvla::Rng;
using ttvla::sim::CollisionShape;
using V2 = Eigen::Vector2d;
using V3 = Eigen::Vector3d;

namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr uint64_t kSeed = 20240611;  // fixed: the committed assets are this seed's output

// ------------------------------------------------------------------------------------------------
// Geometry toolkit: parametric surfaces with numeric normals, assembled into one part per asset.

struct Part {
  std::vector<V3> p, n;
  std::vector<V2> uv;
  std::vector<std::array<uint32_t, 3>> tri;

  uint32_t add(const V3& position, const V3& normal, const V2& tex) {
    p.push_back(position);
    n.push_back(normal.normalized());
    uv.push_back(tex);
    return static_cast<uint32_t>(p.size() - 1);
  }
  void triangle(uint32_t a, uint32_t b, uint32_t c) {
    // Zero-area triangles (poles, creases made by repeated profile points) are dropped.
    if ((p[b] - p[a]).cross(p[c] - p[a]).squaredNorm() < 1e-18) return;
    tri.push_back({a, b, c});
  }
  void append(const Part& other) {
    const uint32_t base = static_cast<uint32_t>(p.size());
    p.insert(p.end(), other.p.begin(), other.p.end());
    n.insert(n.end(), other.n.begin(), other.n.end());
    uv.insert(uv.end(), other.uv.begin(), other.uv.end());
    for (const auto& t : other.tri) tri.push_back({t[0] + base, t[1] + base, t[2] + base});
  }
  Part& transform(const Eigen::Affine3d& m) {
    const Eigen::Matrix3d normal_matrix = m.linear().inverse().transpose();
    for (auto& x : p) x = m * x;
    for (auto& x : n) x = (normal_matrix * x).normalized();
    return *this;
  }
  Part& translate(const V3& t) { return transform(Eigen::Affine3d(Eigen::Translation3d(t))); }
  Part& flip() {
    for (auto& x : n) x = -x;
    for (auto& t : tri) std::swap(t[1], t[2]);
    return *this;
  }
  Eigen::AlignedBox3d bounds() const {
    Eigen::AlignedBox3d box;
    for (const auto& x : p) box.extend(x);
    return box;
  }
};

Eigen::Affine3d rot(double angle_rad, const V3& axis) {
  return Eigen::Affine3d(Eigen::AngleAxisd(angle_rad, axis.normalized()));
}
Eigen::Affine3d scaling(double x, double y, double z) { return Eigen::Affine3d(Eigen::Scaling(x, y, z)); }

// Texture coordinates: OBJ convention (u right, v up, v = 0 is the image's bottom row).
struct UvRect {
  double u0 = 0, v0 = 0, u1 = 1, v1 = 1;
  V2 at(double u, double v) const { return {u0 + u * (u1 - u0), v0 + v * (v1 - v0)}; }
};

using SurfaceFn = std::function<V3(double u, double v)>;
using UvFn = std::function<V2(double u, double v, const V3& p)>;

UvFn rect_uv(const UvRect& r) {
  return [r](double u, double v, const V3&) { return r.at(u, v); };
}
// Planar projection of x, y in [x0, x1] x [y0, y1] onto the rect.
UvFn planar_uv(const UvRect& r, double x0, double y0, double x1, double y1) {
  return [=](double, double, const V3& p) { return r.at((p.x() - x0) / (x1 - x0), (p.y() - y0) / (y1 - y0)); };
}

// A (nu x nv)-quad grid over f(u, v), u, v in [0, 1]. Normals are df/du x df/dv (numeric), which
// points outward when u runs counter-clockwise about the outward direction; `flip` reverses.
Part surface(int nu, int nv, const SurfaceFn& f, const UvFn& uvf, bool flip = false) {
  Part part;
  const double e = 1e-4;
  auto normal_at = [&](double u, double v) {
    for (double inset : {0.0, 2e-3, 1e-2}) {
      const double vv = std::clamp(v, inset, 1.0 - inset);
      const double ua = std::max(0.0, u - e), ub = std::min(1.0, u + e);
      const double va = std::max(0.0, vv - e), vb = std::min(1.0, vv + e);
      const V3 n = (f(ub, vv) - f(ua, vv)).cross(f(u, vb) - f(u, va));
      if (n.norm() > 1e-14) return V3(flip ? -n : n);
    }
    return V3(0, 0, 1);
  };
  for (int j = 0; j <= nv; ++j) {
    for (int i = 0; i <= nu; ++i) {
      const double u = double(i) / nu, v = double(j) / nv;
      const V3 position = f(u, v);
      part.add(position, normal_at(u, v), uvf(u, v, position));
    }
  }
  for (int j = 0; j < nv; ++j) {
    for (int i = 0; i < nu; ++i) {
      const uint32_t a = j * (nu + 1) + i, b = a + 1, d = a + (nu + 1), c = d + 1;
      if (flip) {
        part.triangle(a, c, b);
        part.triangle(a, d, c);
      } else {
        part.triangle(a, b, c);
        part.triangle(a, c, d);
      }
    }
  }
  return part;
}

// Piecewise-linear interpolation of profile points by index: rows sit exactly on the points, and a
// repeated point makes a crease (its two rows take the normals of the two sides).
V2 profile_at(const std::vector<V2>& profile, double v) {
  const double s = std::clamp(v, 0.0, 1.0) * double(profile.size() - 1);
  const size_t i = std::min(profile.size() - 2, size_t(s));
  const double t = s - double(i);
  return (1 - t) * profile[i] + t * profile[i + 1];
}

// Arc-length fraction of each profile point (for texture v).
std::vector<double> arc_fractions(const std::vector<V2>& profile) {
  std::vector<double> s(profile.size(), 0.0);
  for (size_t i = 1; i < profile.size(); ++i) s[i] = s[i - 1] + (profile[i] - profile[i - 1]).norm();
  for (auto& x : s) x = s.back() > 0 ? x / s.back() : 0.0;
  return s;
}

// Surface of revolution about z: profile (radius, z) from the start of the surface to its end;
// outward normals when the profile runs bottom-to-top on the outside (it may turn over a rim and
// run down an inner wall). `radial(angle, v)` scales the radius (lobes, dents).
Part lathe(const std::vector<V2>& profile, int segments, const UvRect& uv,
           const std::function<double(double, double)>& radial = nullptr) {
  const auto fractions = arc_fractions(profile);
  const int rows = int(profile.size()) - 1;
  SurfaceFn f = [&](double u, double v) {
    const V2 rz = profile_at(profile, v);
    const double a = 2 * kPi * u;
    const double r = rz.x() * (radial ? radial(a, v) : 1.0);
    return V3(r * std::cos(a), r * std::sin(a), rz.y());
  };
  UvFn uvf = [&](double u, double v, const V3&) {
    const double s = v * rows;
    const size_t i = std::min(size_t(rows - 1), size_t(s));
    const double t = s - double(i);
    return uv.at(u, (1 - t) * fractions[i] + t * fractions[i + 1]);
  };
  return surface(segments, rows, f, uvf);
}

// A lathe whose texture is a planar projection from above (discs: plates, pizzas, records).
Part lathe_planar(const std::vector<V2>& profile, int segments, const UvRect& uv, double radius_m) {
  const int rows = int(profile.size()) - 1;
  SurfaceFn f = [&](double u, double v) {
    const V2 rz = profile_at(profile, v);
    const double a = 2 * kPi * u;
    return V3(rz.x() * std::cos(a), rz.x() * std::sin(a), rz.y());
  };
  return surface(segments, rows, f, planar_uv(uv, -radius_m, -radius_m, radius_m, radius_m));
}

// Samples a smooth profile function r(t), z(t), t in [0, 1] into n + 1 points.
std::vector<V2> sample_profile(int n, const std::function<V2(double)>& g) {
  std::vector<V2> out;
  for (int i = 0; i <= n; ++i) out.push_back(g(double(i) / n));
  return out;
}

// Ellipsoid with radii (rx, ry, rz) centred at the origin.
Part ellipsoid(const V3& radii, int segments, const UvRect& uv) {
  auto profile = sample_profile(segments / 2, [](double t) {
    const double polar = kPi * (t - 0.5);
    return V2(std::cos(polar), std::sin(polar));
  });
  profile.front() = V2(0, -1);
  profile.back() = V2(0, 1);
  Part part = lathe(profile, segments, uv);
  return part.transform(scaling(radii.x(), radii.y(), radii.z()));
}

// A tube swept along a path (parallel-transport frames), radius r(v), closed at the ends when
// the radius goes to zero there. `section(angle)` scales the radius around the tube (ridges).
Part tube(const std::vector<V3>& path, int segments, int rows, const std::function<double(double)>& radius,
          const UvRect& uv, const std::function<double(double)>& section = nullptr) {
  // Resample the polyline by arc length, then build frames.
  std::vector<double> s(path.size(), 0.0);
  for (size_t i = 1; i < path.size(); ++i) s[i] = s[i - 1] + (path[i] - path[i - 1]).norm();
  auto point = [&](double v) {
    const double target = std::clamp(v, 0.0, 1.0) * s.back();
    size_t i = 0;
    while (i + 2 < path.size() && s[i + 1] < target) ++i;
    const double len = s[i + 1] - s[i];
    const double t = len > 0 ? (target - s[i]) / len : 0.0;
    return V3((1 - t) * path[i] + t * path[i + 1]);
  };
  const int frames_n = 400;
  std::vector<V3> centre(frames_n + 1), tangent(frames_n + 1), normal(frames_n + 1), binormal(frames_n + 1);
  for (int k = 0; k <= frames_n; ++k) {
    const double v = double(k) / frames_n;
    centre[k] = point(v);
    tangent[k] = (point(std::min(1.0, v + 1e-3)) - point(std::max(0.0, v - 1e-3))).normalized();
  }
  {
    V3 guess = std::abs(tangent[0].z()) < 0.9 ? V3(0, 0, 1) : V3(1, 0, 0);
    normal[0] = (guess - guess.dot(tangent[0]) * tangent[0]).normalized();
    for (int k = 1; k <= frames_n; ++k) {
      V3 nk = normal[k - 1] - normal[k - 1].dot(tangent[k]) * tangent[k];
      normal[k] = nk.normalized();
    }
    for (int k = 0; k <= frames_n; ++k) binormal[k] = tangent[k].cross(normal[k]);
  }
  SurfaceFn f = [=](double u, double v) {
    const double x = std::clamp(v, 0.0, 1.0) * frames_n;
    const int k = std::min(frames_n - 1, int(x));
    const double t = x - k;
    const V3 c = (1 - t) * centre[k] + t * centre[k + 1];
    const V3 nn = ((1 - t) * normal[k] + t * normal[k + 1]).normalized();
    const V3 bb = ((1 - t) * binormal[k] + t * binormal[k + 1]).normalized();
    const double a = 2 * kPi * u;
    const double r = radius(v) * (section ? section(a) : 1.0);
    // Outward for u counter-clockwise about the tangent: du x dv = N at u = 0.
    return V3(c + r * (std::cos(a) * nn + std::sin(a) * bb));
  };
  // du x dv = B x T = N at u = 0: outward.
  return surface(segments, rows, f, rect_uv(uv));
}

// Flat disc (normal +z or -z) of radius r at height z with planar texture coordinates.
Part disc(double radius_m, double z_m, bool up, int segments, const UvRect& uv) {
  SurfaceFn f = [=](double u, double v) {
    const double a = 2 * kPi * u, r = radius_m * (1.0 - v);
    return V3(r * std::cos(a), r * std::sin(a), z_m);
  };
  Part part = surface(segments, 1, f, planar_uv(uv, -radius_m, -radius_m, radius_m, radius_m));
  if ((part.n[0].z() < 0) == up) part.flip();
  return part;
}

// A prism: convex polygon (counter-clockwise in xy) extruded from z0 to z1; the top and bottom
// get a planar projection of the polygon's bounding box onto `top`, the sides `side`.
Part prism(const std::vector<V2>& polygon, double z0, double z1, const UvRect& top, const UvRect& side) {
  Part part;
  Eigen::AlignedBox2d box;
  for (const auto& q : polygon) box.extend(q);
  auto planar = [&](const V2& q) {
    return top.at((q.x() - box.min().x()) / box.sizes().x(), (q.y() - box.min().y()) / box.sizes().y());
  };
  const V2 centroid = box.center();
  for (int face = 0; face < 2; ++face) {
    const double z = face == 0 ? z1 : z0;
    const V3 normal(0, 0, face == 0 ? 1 : -1);
    const uint32_t centre = part.add(V3(centroid.x(), centroid.y(), z), normal, planar(centroid));
    std::vector<uint32_t> ring;
    for (const auto& q : polygon) ring.push_back(part.add(V3(q.x(), q.y(), z), normal, planar(q)));
    for (size_t i = 0; i < ring.size(); ++i) {
      const uint32_t a = ring[i], b = ring[(i + 1) % ring.size()];
      if (face == 0)
        part.triangle(centre, a, b);
      else
        part.triangle(centre, b, a);
    }
  }
  double perimeter = 0;
  for (size_t i = 0; i < polygon.size(); ++i) perimeter += (polygon[(i + 1) % polygon.size()] - polygon[i]).norm();
  double walked = 0;
  for (size_t i = 0; i < polygon.size(); ++i) {
    const V2 a = polygon[i], b = polygon[(i + 1) % polygon.size()];
    const V2 edge = b - a;
    const V3 normal = V3(edge.y(), -edge.x(), 0).normalized();
    const double ua = walked / perimeter, ub = (walked + edge.norm()) / perimeter;
    walked += edge.norm();
    const uint32_t p0 = part.add(V3(a.x(), a.y(), z0), normal, side.at(ua, 0));
    const uint32_t p1 = part.add(V3(b.x(), b.y(), z0), normal, side.at(ub, 0));
    const uint32_t p2 = part.add(V3(b.x(), b.y(), z1), normal, side.at(ub, 1));
    const uint32_t p3 = part.add(V3(a.x(), a.y(), z1), normal, side.at(ua, 1));
    part.triangle(p0, p1, p2);
    part.triangle(p0, p2, p3);
  }
  return part;
}

// Rounded rectangle, counter-clockwise, centred, w along x and h along y.
std::vector<V2> rounded_rect(double w, double h, double r, int corner_segments = 6) {
  std::vector<V2> out;
  const V2 centres[4] = {{w / 2 - r, -h / 2 + r}, {w / 2 - r, h / 2 - r}, {-w / 2 + r, h / 2 - r}, {-w / 2 + r, -h / 2 + r}};
  for (int c = 0; c < 4; ++c) {
    for (int k = 0; k <= corner_segments; ++k) {
      const double a = -kPi / 2 + c * kPi / 2 + (kPi / 2) * k / corner_segments;
      out.push_back(centres[c] + r * V2(std::cos(a), std::sin(a)));
    }
  }
  return out;
}

Part box(const V3& centre, const V3& size, const UvRect& top, const UvRect& side) {
  Part part = prism(rounded_rect(size.x(), size.y(), 1e-4, 1), -size.z() / 2, size.z() / 2, top, side);
  return part.translate(centre);
}

// A sheet over a rectangle: top heightfield z = top(x, y), flat bottom at z = bottom_z, and side
// walls; nx x ny quads. Top texture planar over the rectangle.
Part sheet(double w, double h, int nx, int ny, const std::function<double(double, double)>& top, double bottom_z,
           const UvRect& top_uv, const UvRect& side_uv) {
  Part part;
  auto xy = [&](double u, double v) { return V2((u - 0.5) * w, (v - 0.5) * h); };
  part.append(surface(nx, ny, [&](double u, double v) { V2 q = xy(u, v); return V3(q.x(), q.y(), top(q.x(), q.y())); },
                      rect_uv(top_uv)));
  part.append(surface(nx, ny, [&](double u, double v) { V2 q = xy(u, v); return V3(q.x(), q.y(), bottom_z); },
                      rect_uv(top_uv), true));
  // Side walls, one per edge, walking the boundary counter-clockwise.
  const V2 corners[5] = {{0, 0}, {1, 0}, {1, 1}, {0, 1}, {0, 0}};
  for (int e = 0; e < 4; ++e) {
    const V2 a = corners[e], b = corners[e + 1];
    const int n = (e % 2 == 0) ? nx : ny;
    part.append(surface(n, 1, [&](double u, double v) {
      const V2 uv2 = a + u * (b - a);
      const V2 q = xy(uv2.x(), uv2.y());
      const double z = v * top(q.x(), q.y()) + (1 - v) * bottom_z;
      return V3(q.x(), q.y(), z);
    }, rect_uv(side_uv)));
  }
  return part;
}

// 3-D smooth noise: a sum of plane waves with random directions, frequencies and phases.
class WaveNoise {
 public:
  WaveNoise(Rng& rng, int waves, double base_frequency) {
    for (int i = 0; i < waves; ++i) {
      V3 d(rng.normal(), rng.normal(), rng.normal());
      dirs_.push_back(d.normalized());
      freq_.push_back(base_frequency * (0.6 + 0.8 * rng.uniform()));
      phase_.push_back(2 * kPi * rng.uniform());
    }
  }
  double operator()(const V3& p) const {
    double sum = 0;
    for (size_t i = 0; i < dirs_.size(); ++i) sum += std::sin(freq_[i] * dirs_[i].dot(p) + phase_[i]);
    return sum / std::sqrt(double(dirs_.size()));
  }

 private:
  std::vector<V3> dirs_;
  std::vector<double> freq_, phase_;
};

// Recomputes smooth normals from the triangles, merging vertices at equal positions (seams).
void smooth_normals(Part* part) {
  std::map<std::array<long long, 3>, V3> sums;
  auto key = [](const V3& x) {
    return std::array<long long, 3>{std::llround(x.x() * 1e6), std::llround(x.y() * 1e6), std::llround(x.z() * 1e6)};
  };
  for (const auto& t : part->tri) {
    const V3 face = (part->p[t[1]] - part->p[t[0]]).cross(part->p[t[2]] - part->p[t[0]]);
    for (int k = 0; k < 3; ++k) sums.try_emplace(key(part->p[t[k]]), V3::Zero()).first->second += face;
  }
  for (size_t i = 0; i < part->p.size(); ++i) {
    const V3 s = sums.at(key(part->p[i]));
    if (s.norm() > 1e-20) part->n[i] = s.normalized();
  }
}

// ------------------------------------------------------------------------------------------------
// Texture toolkit (OpenCV, BGR images; colours are given as RGB in 0..1).

cv::Scalar rgb(double r, double g, double b) { return cv::Scalar(b * 255, g * 255, r * 255); }

// An atlas: a square canvas of cells; parts map into cell rects (inset so mipmaps bleed less).
struct Atlas {
  cv::Mat image;
  explicit Atlas(int size_px = 256, cv::Scalar background = cv::Scalar(128, 128, 128))
      : image(size_px, size_px, CV_8UC3, background) {}
  int size() const { return image.cols; }
  // Pixel rect of grid cell (col, row) on a cols x rows grid, spanning (w, h) cells.
  cv::Rect cell(int col, int row, int cols = 4, int rows = 4, int w = 1, int h = 1) const {
    const int cw = size() / cols, ch = size() / rows;
    return cv::Rect(col * cw, row * ch, cw * w, ch * h);
  }
  // UvRect of a pixel rect (v up: the top row of the image is v = 1), inset by `inset_px`.
  UvRect uv(const cv::Rect& r, double inset_px = 3.0) const {
    const double s = size();
    return UvRect{(r.x + inset_px) / s, 1.0 - (r.y + r.height - inset_px) / s, (r.x + r.width - inset_px) / s,
                  1.0 - (r.y + inset_px) / s};
  }
};

// Periodic smooth noise in [-1, 1] (roughly), w x h, features of about cell_x_px x cell_y_px.
cv::Mat periodic_noise(int w, int h, double cell_x_px, double cell_y_px, Rng& rng) {
  const int gw = std::max(2, int(std::lround(w / cell_x_px))), gh = std::max(2, int(std::lround(h / cell_y_px)));
  cv::Mat grid(gh, gw, CV_32F);
  for (int y = 0; y < gh; ++y)
    for (int x = 0; x < gw; ++x) grid.at<float>(y, x) = float(rng.uniform(-1.0, 1.0));
  cv::Mat tiled;
  cv::repeat(grid, 3, 3, tiled);
  cv::Mat big;
  cv::resize(tiled, big, cv::Size(3 * w, 3 * h), 0, 0, cv::INTER_CUBIC);
  return big(cv::Rect(w, h, w, h)).clone();
}
cv::Mat periodic_noise(int w, int h, double cell_px, Rng& rng) { return periodic_noise(w, h, cell_px, cell_px, rng); }

// Multi-octave periodic noise.
cv::Mat fractal_noise(int w, int h, double cell_px, int octaves, Rng& rng) {
  cv::Mat sum = cv::Mat::zeros(h, w, CV_32F);
  double amp = 1.0, total = 0.0;
  for (int o = 0; o < octaves; ++o) {
    sum += amp * periodic_noise(w, h, std::max(2.0, cell_px / (1 << o)), rng);
    total += amp;
    amp *= 0.5;
  }
  return sum / total;
}

// Fills a rect with a colour modulated by noise (amplitude in 0..1 of brightness).
void fill_noisy(cv::Mat& img, const cv::Rect& r, cv::Scalar colour, double amplitude, double cell_px, Rng& rng) {
  cv::Mat noise = fractal_noise(r.width, r.height, cell_px, 3, rng);
  cv::Mat roi = img(r);
  for (int y = 0; y < r.height; ++y) {
    for (int x = 0; x < r.width; ++x) {
      const double k = 1.0 + amplitude * noise.at<float>(y, x);
      cv::Vec3b& px = roi.at<cv::Vec3b>(y, x);
      for (int c = 0; c < 3; ++c) px[c] = cv::saturate_cast<uchar>(colour[c] * k);
    }
  }
}

void fill(cv::Mat& img, const cv::Rect& r, cv::Scalar colour) { cv::rectangle(img, r, colour, cv::FILLED); }

// Blends a colour over a rect: img = (1 - alpha) img + alpha colour.
void tint(cv::Mat& img, const cv::Rect& r, cv::Scalar colour, double alpha) {
  cv::Mat roi = img(r);
  cv::addWeighted(roi, 1.0 - alpha, cv::Mat(roi.size(), roi.type(), colour), alpha, 0.0, roi);
}

// Horizontal "text" lines: short dark dashes of random lengths, like print seen from afar.
void text_lines(cv::Mat& img, const cv::Rect& r, int line_px, int gap_px, cv::Scalar ink, Rng& rng) {
  for (int y = r.y + gap_px; y + line_px <= r.y + r.height - gap_px / 2; y += line_px + gap_px) {
    int x = r.x + 2;
    while (x < r.x + r.width - 4) {
      const int len = 3 + int(rng.below(std::max(2, r.width / 5)));
      const int end = std::min(x + len, r.x + r.width - 2);
      cv::rectangle(img, cv::Point(x, y), cv::Point(end, y + line_px - 1), ink, cv::FILLED);
      x = end + 2 + int(rng.below(3));
    }
  }
}

// ------------------------------------------------------------------------------------------------
// Output: OBJ and PNG writers (deterministic text and compression settings).

std::string fmt(const char* f, double a) {
  char buf[32];
  std::snprintf(buf, sizeof buf, f, a);
  std::string s(buf);
  // Shortest stable text: no trailing zeros, no negative zero.
  if (s.find('.') != std::string::npos) {
    s.erase(s.find_last_not_of('0') + 1);
    if (s.back() == '.') s.pop_back();
  }
  if (s == "-0") s = "0";
  return s;
}

size_t write_obj(const Part& part, const fs::path& path, const std::string& comment) {
  // Positions, normals and texture coordinates are deduplicated separately (smaller files).
  std::map<std::string, int> vmap, nmap, tmap;
  std::vector<std::string> vs, ns, ts;
  auto intern = [](std::map<std::string, int>& m, std::vector<std::string>& list, const std::string& s) {
    auto it = m.find(s);
    if (it != m.end()) return it->second;
    list.push_back(s);
    return m[s] = int(list.size());
  };
  std::vector<std::array<int, 3>> corner(part.p.size());
  for (size_t i = 0; i < part.p.size(); ++i) {
    const V3& x = part.p[i];
    const V3& n = part.n[i];
    const V2& t = part.uv[i];
    // 0.1 mm positions, 1/1000 texture coordinates (a quarter texel at 256 px).
    corner[i][0] = intern(vmap, vs, fmt("%.4f", x.x()) + " " + fmt("%.4f", x.y()) + " " + fmt("%.4f", x.z()));
    corner[i][1] = intern(tmap, ts, fmt("%.3f", t.x()) + " " + fmt("%.3f", t.y()));
    corner[i][2] = intern(nmap, ns, fmt("%.3f", n.x()) + " " + fmt("%.3f", n.y()) + " " + fmt("%.3f", n.z()));
  }
  std::ostringstream out;
  out << "# " << comment << "\n# generated by ttvla-make-assets; metres, z up, origin at the collision centre\n";
  for (const auto& s : vs) out << "v " << s << "\n";
  for (const auto& s : ts) out << "vt " << s << "\n";
  for (const auto& s : ns) out << "vn " << s << "\n";
  for (const auto& t : part.tri) {
    out << "f";
    for (int k = 0; k < 3; ++k) {
      const auto& c = corner[t[k]];
      out << " " << c[0] << "/" << c[1] << "/" << c[2];
    }
    out << "\n";
  }
  std::ofstream file(path, std::ios::binary);
  if (!file) throw std::runtime_error("cannot write " + path.string());
  file << out.str();
  return part.tri.size();
}

void write_png(const cv::Mat& bgr, const fs::path& path) {
  if (!cv::imwrite(path.string(), bgr, {cv::IMWRITE_PNG_COMPRESSION, 9, cv::IMWRITE_PNG_STRATEGY,
                                         cv::IMWRITE_PNG_STRATEGY_DEFAULT}))
    throw std::runtime_error("cannot write " + path.string());
}

// ------------------------------------------------------------------------------------------------
// Asset descriptions.

struct Asset {
  std::string id, display_name;
  bool training = true;
  CollisionShape shape;
  double mass_kg = 0.1;   // objects only
  double friction = 1.5;
  V3 color = V3::Ones();  // representative colour
  Part mesh;              // built in a table frame (z = 0 on the table) and re-centred on write
  double visual_margin_m = 0.012;  // how far the mesh may reach beyond the primitive's footprint
  double visual_top_m = 0.012;     // ... and above its top
  cv::Mat texture;        // BGR
};

CollisionShape cylinder(double r, double len, char axis) {
  CollisionShape s;
  s.kind = CollisionShape::Kind::Cylinder;
  s.radius_m = r;
  s.length_m = len;
  s.axis = axis;
  return s;
}
CollisionShape capsule(double r, double len, char axis) {
  CollisionShape s = cylinder(r, len, axis);
  s.kind = CollisionShape::Kind::Capsule;
  return s;
}
CollisionShape sphere(double r) {
  CollisionShape s;
  s.kind = CollisionShape::Kind::Sphere;
  s.radius_m = r;
  return s;
}
CollisionShape box_shape(double x, double y, double z) {
  CollisionShape s;
  s.kind = CollisionShape::Kind::Box;
  s.box_size_m = V3(x, y, z);
  return s;
}

Asset object_asset(const std::string& id, const std::string& name, bool training, CollisionShape shape, double mass_kg) {
  Asset a;
  a.id = id;
  a.display_name = name;
  a.training = training;
  a.shape = shape;
  a.mass_kg = mass_kg;
  return a;
}

// Rotates a part built along z (a lathe) so that its axis is x: z -> x, x -> y, y -> z.
Part& lay_along_x(Part& part) {
  Eigen::Matrix3d m;
  m << 0, 0, 1, 1, 0, 0, 0, 1, 0;
  Eigen::Affine3d a = Eigen::Affine3d::Identity();
  a.linear() = m;
  return part.transform(a);
}

// ----- training objects --------------------------------------------------------------------------

Asset carrot(Rng& rng) {
  Asset a = object_asset("carrot", "carrot", true, cylinder(0.018, 0.12, 'x'), 0.06);
  Atlas atlas;
  const cv::Rect body = atlas.cell(0, 0, 2, 2, 2, 1), leaf = atlas.cell(0, 1, 2, 2);
  fill_noisy(atlas.image, body, rgb(0.93, 0.45, 0.08), 0.08, 16, rng);
  for (int i = 0; i < 22; ++i) {  // the carrot's transverse ridges
    const int x = body.x + 4 + int(rng.below(body.width - 8));
    const int y0 = body.y + int(rng.below(body.height / 2)), len = 10 + int(rng.below(40));
    cv::line(atlas.image, {x, y0}, {x + int(rng.below(3)) - 1, y0 + len}, rgb(0.72, 0.3, 0.04), 2);
  }
  fill_noisy(atlas.image, leaf, rgb(0.2, 0.55, 0.12), 0.15, 8, rng);
  // Body along +z of the lathe: tip at z = -0.06, crown at z = 0.04.
  auto profile = sample_profile(14, [](double t) {
    const double z = -0.06 + 0.1 * t;
    double r = 0.0025 + 0.0155 * std::pow(t, 0.7);
    if (t > 0.85) r *= std::sqrt(std::max(0.0, 1.0 - std::pow((t - 0.85) / 0.15, 2)) * 0.6 + 0.4);
    return V2(r, z);
  });
  profile.front().x() = 0;
  profile.back().x() = 0;
  Part carrot_body = lathe(profile, 24, atlas.uv(body));
  a.mesh.append(lay_along_x(carrot_body));
  // Leaf stalks fanning out of the crown.
  for (int k = 0; k < 5; ++k) {
    const double ang = 2 * kPi * k / 5 + 0.3;
    const V3 dir = V3(1.0, 0.45 * std::cos(ang), 0.45 * std::sin(ang)).normalized();
    std::vector<V3> path{V3(0.036, 0, 0), V3(0.036, 0, 0) + 0.024 * dir};
    a.mesh.append(tube(path, 6, 4, [](double v) { return 0.0025 * (1 - 0.6 * v); }, atlas.uv(leaf)));
  }
  a.mesh.translate(V3(0, 0, 0.018));  // table frame: axis at the radius
  a.color = V3(0.93, 0.45, 0.08);
  a.texture = atlas.image;
  return a;
}

Asset kitchen_shovel(Rng& rng) {
  Asset a = object_asset("kitchen_shovel", "kitchen shovel", true, box_shape(0.04, 0.12, 0.03), 0.09);
  Atlas atlas;
  const cv::Rect blade = atlas.cell(0, 0, 2, 2), handle = atlas.cell(1, 0, 2, 2), side = atlas.cell(0, 1, 2, 2);
  fill_noisy(atlas.image, blade, rgb(0.72, 0.74, 0.76), 0.05, 32, rng);
  for (int i = 0; i < 4; ++i) {  // slots of a slotted turner
    const int x = blade.x + 18 + i * 25;
    cv::rectangle(atlas.image, {x, blade.y + 40}, {x + 9, blade.y + 110}, rgb(0.15, 0.15, 0.16), cv::FILLED);
  }
  fill_noisy(atlas.image, handle, rgb(0.12, 0.12, 0.13), 0.1, 16, rng);
  fill(atlas.image, side, rgb(0.6, 0.62, 0.64));
  // Blade: a slightly trapezoidal plate at the -y end.
  std::vector<V2> blade_poly = {{-0.02, -0.06}, {0.02, -0.06}, {0.016, -0.012}, {-0.016, -0.012}};
  a.mesh.append(prism(blade_poly, 0.0, 0.003, atlas.uv(blade), atlas.uv(side)));
  // Neck rising from the blade to the handle, then the handle.
  std::vector<V3> neck{{0, -0.016, 0.002}, {0, -0.004, 0.008}, {0, 0.004, 0.013}};
  a.mesh.append(tube(neck, 10, 6, [](double) { return 0.004; }, atlas.uv(side)));
  // A flat grip, about as wide as the blade (and the collision box): 7 mm half-height, 2.3x wider.
  std::vector<V3> grip{{0, 0.0, 0.012}, {0, 0.058, 0.02}};
  a.mesh.append(tube(grip, 20, 10, [](double v) {
    const double r = 0.007;
    const double end = std::min(v, 1 - v) / 0.08;  // rounded ends
    return end < 1 ? r * std::sqrt(std::max(0.0, 1 - (1 - end) * (1 - end))) : r;
  }, atlas.uv(handle), [](double ang) { return 1.0 / std::sqrt(std::pow(std::cos(ang), 2) + std::pow(std::sin(ang) / 2.3, 2)); }));
  a.color = V3(0.5, 0.5, 0.52);
  a.texture = atlas.image;
  return a;
}

Asset bread(Rng& rng) {
  Asset a = object_asset("bread", "bread", true, box_shape(0.05, 0.10, 0.05), 0.12);
  Atlas atlas;
  const cv::Rect crust = atlas.cell(0, 0, 1, 1);
  fill_noisy(atlas.image, crust, rgb(0.78, 0.5, 0.22), 0.12, 12, rng);
  // Browner top band (u around the section: the top is the middle of the section's range).
  cv::Mat top_tint(crust.height, crust.width, CV_8UC3, rgb(0.55, 0.3, 0.1));
  for (int y = 0; y < crust.height; ++y) {
    for (int x = 0; x < crust.width; ++x) {
      const double t = std::exp(-std::pow((x - crust.width * 0.5) / (crust.width * 0.18), 2));
      cv::Vec3b& px = atlas.image.at<cv::Vec3b>(y, x);
      const cv::Vec3b& tint = top_tint.at<cv::Vec3b>(y, x);
      for (int c = 0; c < 3; ++c) px[c] = cv::saturate_cast<uchar>(px[c] * (1 - 0.45 * t) + tint[c] * 0.45 * t);
    }
  }
  for (int i = 0; i < 4; ++i) {  // score marks across the top
    const int y = 40 + i * 50;
    cv::line(atlas.image, {100, y}, {156, y + 18}, rgb(0.92, 0.78, 0.5), 7);
  }
  // Loaf: a rounded section in x-z lofted along y with rounded ends.
  const double w = 0.049, hgt = 0.049;
  SurfaceFn f = [=](double u, double v) {
    // Section: a superellipse bottom half (flat-ish sides) and a dome top, u clockwise from the
    // bottom centre seen from +y.
    const double a = 2 * kPi * u - kPi / 2;
    const double c = std::cos(a), s = std::sin(a);
    const double sx = (c >= 0 ? 1 : -1) * std::pow(std::abs(c), 0.45);
    const double sz = s < 0 ? -(std::pow(std::abs(s), 0.3)) : std::pow(s, 0.9);
    const double y = -0.049 + 0.098 * v;
    // Rounded ends: the section shrinks towards a point on the table at each end.
    const double end = std::min(v, 1 - v) / 0.15;
    const double k = end < 1 ? std::sqrt(std::max(0.0, 1 - (1 - end) * (1 - end))) : 1.0;
    return V3(0.5 * w * sx * k, y, hgt * k * (0.5 + 0.5 * sz));
  };
  Part loaf = surface(24, 18, f, rect_uv(atlas.uv(crust)));
  // Make sure the triangles face outward (this section parameterisation runs clockwise).
  if (loaf.n[size_t(25 * 9 + 6)].dot(loaf.p[size_t(25 * 9 + 6)] - V3(0, 0, hgt / 2)) < 0) loaf.flip();
  smooth_normals(&loaf);
  a.mesh.append(loaf);
  a.color = V3(0.72, 0.45, 0.2);
  a.texture = atlas.image;
  return a;
}

Asset plastic_bottle(Rng& rng) {
  Asset a = object_asset("plastic_bottle", "plastic bottle", true, cylinder(0.022, 0.14, 'x'), 0.05);
  Atlas atlas;
  const cv::Rect plastic = atlas.cell(0, 0, 2, 2), label = atlas.cell(1, 0, 2, 2), cap = atlas.cell(0, 1, 2, 2);
  fill_noisy(atlas.image, plastic, rgb(0.62, 0.8, 0.92), 0.04, 32, rng);
  for (int y = plastic.y + 10; y < plastic.y + plastic.height; y += 22)  // moulded rings
    cv::line(atlas.image, {plastic.x, y}, {plastic.x + plastic.width, y}, rgb(0.5, 0.7, 0.86), 3);
  fill(atlas.image, label, rgb(0.1, 0.35, 0.8));
  cv::rectangle(atlas.image, {label.x, label.y + 40}, {label.x + label.width, label.y + 88}, rgb(0.95, 0.97, 1.0), cv::FILLED);
  cv::ellipse(atlas.image, {label.x + 64, label.y + 64}, {30, 14}, 0, 0, 360, rgb(0.1, 0.6, 0.95), cv::FILLED);
  fill(atlas.image, cap, rgb(0.1, 0.3, 0.85));
  // Profile along the lathe axis (later x): base at -0.07, cap top at +0.07.
  std::vector<V2> base, body, shoulder;
  base = sample_profile(6, [](double t) {
    const double a = 0.5 * kPi * t;
    return V2(0.0205 * std::sin(a), -0.07 + 0.004 * (1 - std::cos(a)));
  });
  body = {{0.0205, -0.066}, {0.022, -0.06}, {0.022, -0.035}};
  std::vector<V2> mid = {{0.022, -0.035}, {0.0215, -0.03}, {0.0215, 0.0}, {0.022, 0.005}};
  shoulder = sample_profile(10, [](double t) {
    const double r = 0.022 - (0.022 - 0.0095) * (1 - std::cos(kPi * t)) / 2;
    return V2(r, 0.005 + 0.04 * t);
  });
  shoulder.push_back({0.0095, 0.053});
  for (size_t i = 0; i < body.size(); ++i) base.push_back(body[i]);
  a.mesh.append(lathe(base, 24, atlas.uv(plastic)));
  a.mesh.append(lathe(mid, 24, atlas.uv(label)));
  a.mesh.append(lathe(shoulder, 24, atlas.uv(plastic)));
  std::vector<V2> cap_profile = {{0.0095, 0.053}, {0.0112, 0.054}, {0.0112, 0.054}, {0.0112, 0.068},
                                 {0.0112, 0.068}, {0.0095, 0.07}, {0.0, 0.07}};
  a.mesh.append(lathe(cap_profile, 24, atlas.uv(cap), [](double ang, double) { return 1.0 + 0.03 * std::cos(24 * ang); }));
  lay_along_x(a.mesh);
  a.mesh.translate(V3(0, 0, 0.022));
  a.color = V3(0.55, 0.75, 0.9);
  a.texture = atlas.image;
  return a;
}

Asset soda_can(Rng& rng) {
  Asset a = object_asset("soda_can", "soda can", true, cylinder(0.026, 0.095, 'z'), 0.15);
  Atlas atlas;
  const cv::Rect label = atlas.cell(0, 0, 1, 2), metal = atlas.cell(0, 1, 2, 2), top = atlas.cell(1, 1, 2, 2);
  fill(atlas.image, label, rgb(0.82, 0.05, 0.08));
  // A white wave across the label and a bold logo block.
  std::vector<cv::Point> wave;
  for (int x = 0; x <= label.width; x += 4) wave.push_back({label.x + x, label.y + 64 + int(18 * std::sin(x * 2 * kPi / label.width * 2))});
  cv::polylines(atlas.image, wave, false, rgb(1, 1, 1), 9, cv::LINE_AA);
  cv::putText(atlas.image, "FIZZ", {label.x + 20, label.y + 45}, cv::FONT_HERSHEY_DUPLEX, 1.1, rgb(1, 1, 1), 2, cv::LINE_AA);
  cv::putText(atlas.image, "FIZZ", {label.x + 148, label.y + 45}, cv::FONT_HERSHEY_DUPLEX, 1.1, rgb(1, 1, 1), 2, cv::LINE_AA);
  fill_noisy(atlas.image, metal, rgb(0.78, 0.79, 0.8), 0.05, 8, rng);
  fill_noisy(atlas.image, top, rgb(0.75, 0.76, 0.78), 0.04, 16, rng);
  cv::circle(atlas.image, {top.x + 64, top.y + 64}, 52, rgb(0.6, 0.61, 0.63), 3);
  cv::ellipse(atlas.image, {top.x + 64, top.y + 40}, {14, 9}, 0, 0, 360, rgb(0.45, 0.46, 0.48), 3);
  const double h = 0.095;
  std::vector<V2> bottom = {{0.0, 0.003}, {0.017, 0.003}, {0.021, 0.0}, {0.023, 0.001}, {0.026, 0.008}};
  std::vector<V2> body = {{0.026, 0.008}, {0.026, 0.085}};
  std::vector<V2> neck = {{0.026, 0.085}, {0.0225, 0.092}, {0.0225, h}, {0.0225, h}, {0.021, h}, {0.021, h - 0.004}};
  a.mesh.append(lathe(bottom, 24, atlas.uv(metal)));
  a.mesh.append(lathe(body, 24, atlas.uv(label)));
  a.mesh.append(lathe(neck, 24, atlas.uv(metal)));
  a.mesh.append(disc(0.021, h - 0.004, true, 24, atlas.uv(top)));
  a.color = V3(0.82, 0.05, 0.08);
  a.texture = atlas.image;
  return a;
}

Asset zucchini(Rng& rng) {
  Asset a = object_asset("zucchini", "zucchini", true, capsule(0.019, 0.09, 'x'), 0.15);
  Atlas atlas;
  const cv::Rect skin = atlas.cell(0, 0, 1, 2), stem = atlas.cell(0, 1, 2, 2);
  fill_noisy(atlas.image, skin, rgb(0.12, 0.33, 0.1), 0.15, 10, rng);
  for (int i = 0; i < 14; ++i) {  // pale speckled stripes along the length (v runs along x)
    const int x = skin.x + i * skin.width / 14 + int(rng.below(6));
    for (int y = skin.y; y < skin.y + skin.height; y += 3 + int(rng.below(5)))
      cv::circle(atlas.image, {x + int(rng.below(5)), y}, 1 + int(rng.below(2)), rgb(0.45, 0.62, 0.32), cv::FILLED);
  }
  fill_noisy(atlas.image, stem, rgb(0.5, 0.55, 0.3), 0.1, 8, rng);
  auto profile = sample_profile(22, [](double t) {
    // From the blossom end (fat, -x) to the stem end (narrower, +x).
    const double x = -0.064 + 0.12 * t;
    const double r = 0.019 - 0.005 * t * t;
    const double end = std::min(t, 1 - t) / 0.12;
    const double k = end < 1 ? std::sqrt(std::max(0.0, 1 - (1 - end) * (1 - end))) : 1.0;
    return V2(r * k, x);
  });
  Part body = lathe(profile, 24, atlas.uv(skin));
  a.mesh.append(lay_along_x(body));
  std::vector<V3> stem_path{{0.054, 0, 0}, {0.062, 0.0, 0.001}, {0.066, 0.0, 0.003}};
  a.mesh.append(tube(stem_path, 8, 4, [](double v) { return v > 0.9 ? 0.004 * (1 - v) * 10 : 0.004; }, atlas.uv(stem)));
  a.mesh.translate(V3(0, 0, 0.019));
  a.color = V3(0.15, 0.35, 0.12);
  a.texture = atlas.image;
  return a;
}

Asset ketchup_bottle(Rng& rng) {
  Asset a = object_asset("ketchup_bottle", "ketchup bottle", true, cylinder(0.025, 0.10, 'z'), 0.15);
  Atlas atlas;
  const cv::Rect body = atlas.cell(0, 0, 2, 2), label = atlas.cell(1, 0, 2, 2), cap = atlas.cell(0, 1, 2, 2);
  fill_noisy(atlas.image, body, rgb(0.72, 0.05, 0.04), 0.06, 32, rng);
  fill(atlas.image, label, rgb(0.97, 0.95, 0.88));
  cv::circle(atlas.image, {label.x + 64, label.y + 60}, 26, rgb(0.85, 0.1, 0.05), cv::FILLED);
  cv::ellipse(atlas.image, {label.x + 64, label.y + 34}, {12, 5}, 0, 0, 360, rgb(0.2, 0.6, 0.15), cv::FILLED);
  cv::rectangle(atlas.image, {label.x + 10, label.y + 100}, {label.x + 118, label.y + 112}, rgb(0.1, 0.45, 0.15), cv::FILLED);
  fill(atlas.image, cap, rgb(0.96, 0.96, 0.94));
  std::vector<V2> lower = {{0.0, 0.0}, {0.02, 0.0}, {0.024, 0.004}, {0.025, 0.015}};
  std::vector<V2> mid = {{0.025, 0.015}, {0.0245, 0.055}};
  std::vector<V2> upper = sample_profile(8, [](double t) {
    return V2(0.0245 - (0.0245 - 0.0125) * (1 - std::cos(kPi * t)) / 2, 0.055 + 0.025 * t);
  });
  std::vector<V2> cap_profile = {{0.0125, 0.08}, {0.0135, 0.08}, {0.0135, 0.08}, {0.0135, 0.094},
                                 {0.0125, 0.099}, {0.004, 0.1}, {0.0, 0.1}};
  a.mesh.append(lathe(lower, 24, atlas.uv(body)));
  a.mesh.append(lathe(mid, 24, atlas.uv(label)));
  a.mesh.append(lathe(upper, 24, atlas.uv(body)));
  a.mesh.append(lathe(cap_profile, 24, atlas.uv(cap)));
  a.color = V3(0.72, 0.06, 0.05);
  a.texture = atlas.image;
  return a;
}

Asset watering_can(Rng& rng) {
  Asset a = object_asset("watering_can", "watering can", true, box_shape(0.05, 0.12, 0.08), 0.2);
  Atlas atlas;
  const cv::Rect paint = atlas.cell(0, 0, 2, 2), dark = atlas.cell(1, 0, 2, 2), rose = atlas.cell(0, 1, 2, 2);
  fill_noisy(atlas.image, paint, rgb(0.15, 0.58, 0.35), 0.06, 32, rng);
  cv::line(atlas.image, {paint.x, paint.y + 20}, {paint.x + paint.width, paint.y + 20}, rgb(0.1, 0.45, 0.26), 4);
  fill_noisy(atlas.image, dark, rgb(0.08, 0.4, 0.22), 0.06, 32, rng);
  fill_noisy(atlas.image, rose, rgb(0.65, 0.66, 0.66), 0.05, 8, rng);
  for (int y = 0; y < 5; ++y)
    for (int x = 0; x < 5; ++x) cv::circle(atlas.image, {rose.x + 24 + x * 20, rose.y + 24 + y * 20}, 3, rgb(0.2, 0.2, 0.2), cv::FILLED);
  const double cy = -0.016, r = 0.0245, h = 0.058;
  std::vector<V2> can_profile = {{0, 0}, {r - 0.002, 0}, {r, 0.002}, {r, h - 0.004}, {r - 0.003, h},
                                 {0.012, h + 0.004}, {0.0, h + 0.005}};
  a.mesh.append(lathe(can_profile, 24, atlas.uv(paint)).translate(V3(0, cy, 0)));
  // Spout from the lower front of the body up to the rose.
  std::vector<V3> spout{{0, cy + 0.018, 0.012}, {0, 0.02, 0.03}, {0, 0.043, 0.056}};
  a.mesh.append(tube(spout, 12, 12, [](double v) { return 0.0065 - 0.0025 * v; }, atlas.uv(dark)));
  std::vector<V3> rose_path{{0, 0.041, 0.054}, {0, 0.05, 0.064}};
  a.mesh.append(tube(rose_path, 14, 4, [](double v) { return 0.004 + 0.006 * v; }, atlas.uv(rose)));
  a.mesh.append(disc(0.01, 0.0, true, 14, atlas.uv(rose)).transform(
      Eigen::Affine3d(Eigen::Translation3d(0, 0.05, 0.064)) * rot(-kPi / 4, V3::UnitX())));
  // Handle: an arc from the lid to the back of the body.
  std::vector<V3> handle;  // an elliptic arc from the lid, up and back, down to the back wall
  for (int k = 0; k <= 20; ++k) {
    const double t = (45.0 + 225.0 * k / 20) * kPi / 180;
    handle.push_back(V3(0, cy - 0.024 + 0.014 * std::cos(t), h - 0.012 + 0.022 * std::sin(t)));
  }
  a.mesh.append(tube(handle, 10, 24, [](double) { return 0.0035; }, atlas.uv(dark)));
  a.color = V3(0.15, 0.55, 0.32);
  a.texture = atlas.image;
  return a;
}

Asset pipe(Rng& rng) {
  Asset a = object_asset("pipe", "pipe", true, cylinder(0.016, 0.13, 'x'), 0.08);
  Atlas atlas;
  const cv::Rect outer = atlas.cell(0, 0, 1, 2), inner = atlas.cell(0, 1, 2, 2), rim = atlas.cell(1, 1, 2, 2);
  fill_noisy(atlas.image, outer, rgb(0.55, 0.57, 0.6), 0.04, 32, rng);
  // Printed marking along the pipe (v runs along the pipe: text runs vertically in the image).
  cv::Mat text(40, outer.height, CV_8UC3, rgb(0.55, 0.57, 0.6));
  cv::putText(text, "PVC-U 32x2.4 DN32", {4, 28}, cv::FONT_HERSHEY_SIMPLEX, 0.55, rgb(0.12, 0.12, 0.14), 1, cv::LINE_AA);
  cv::Mat rotated;
  cv::rotate(text, rotated, cv::ROTATE_90_COUNTERCLOCKWISE);
  rotated.copyTo(atlas.image(cv::Rect(outer.x + 30, outer.y, rotated.cols, rotated.rows)));
  fill(atlas.image, inner, rgb(0.25, 0.26, 0.28));
  fill(atlas.image, rim, rgb(0.65, 0.67, 0.7));
  const double ro = 0.016, ri = 0.0125, hl = 0.065;
  a.mesh.append(lathe({{ro, -hl}, {ro, hl}}, 24, atlas.uv(outer)));
  a.mesh.append(lathe({{ri, hl}, {ri, -hl}}, 24, atlas.uv(inner)));
  a.mesh.append(lathe({{ri, -hl}, {ro, -hl}}, 24, atlas.uv(rim)));
  a.mesh.append(lathe({{ro, hl}, {ri, hl}}, 24, atlas.uv(rim)));
  lay_along_x(a.mesh);
  a.mesh.translate(V3(0, 0, ro));
  a.color = V3(0.55, 0.57, 0.6);
  a.texture = atlas.image;
  return a;
}

Asset toy_bear(Rng& rng) {
  Asset a = object_asset("toy_bear", "toy bear", true, box_shape(0.05, 0.06, 0.07), 0.08);
  Atlas atlas;
  const cv::Rect fur = atlas.cell(0, 0, 2, 2), light = atlas.cell(1, 0, 2, 2), black = atlas.cell(0, 1, 2, 2);
  fill_noisy(atlas.image, fur, rgb(0.55, 0.34, 0.16), 0.2, 4, rng);
  fill_noisy(atlas.image, light, rgb(0.85, 0.68, 0.45), 0.12, 4, rng);
  fill(atlas.image, black, rgb(0.05, 0.04, 0.04));
  const UvRect f = atlas.uv(fur), l = atlas.uv(light), b = atlas.uv(black);
  auto blob = [&](const V3& c, const V3& r, const UvRect& uv, int seg = 12) {
    a.mesh.append(ellipsoid(r, seg, uv).translate(c));
  };
  blob({0.003, 0, 0.024}, {0.019, 0.02, 0.024}, f, 18);     // body
  blob({-0.012, 0, 0.022}, {0.009, 0.013, 0.016}, l);       // belly
  blob({0.0, 0, 0.053}, {0.016, 0.0165, 0.015}, f, 18);     // head
  blob({-0.014, 0, 0.049}, {0.0065, 0.0075, 0.0055}, l);    // muzzle
  blob({-0.0195, 0, 0.051}, {0.002, 0.003, 0.0022}, b, 8);  // nose
  for (double s : {-1.0, 1.0}) {
    blob({-0.0128, s * 0.0065, 0.058}, {0.0018, 0.0018, 0.0022}, b, 8);  // eyes
    blob({0.002, s * 0.0125, 0.065}, {0.004, 0.006, 0.006}, f, 10);      // ears
    blob({0.0, s * 0.0125, 0.065}, {0.0025, 0.0035, 0.0035}, l, 8);
    a.mesh.append(ellipsoid({0.0065, 0.0065, 0.013}, 12, f)
                      .transform(Eigen::Affine3d(Eigen::Translation3d(-0.004, s * 0.021, 0.03)) *
                                 rot(s * 0.5, V3::UnitX()) * rot(-0.5, V3::UnitY())));  // arms
    a.mesh.append(ellipsoid({0.013, 0.0075, 0.0075}, 12, f).translate(V3(-0.011, s * 0.011, 0.0075)));  // legs
    blob({-0.0235, s * 0.011, 0.0075}, {0.0015, 0.006, 0.006}, l, 8);  // foot pads
  }
  // Built facing -x; turned to face +x, towards the cell's camera (in front of the robot).
  a.mesh.transform(rot(kPi, V3::UnitZ()));
  a.color = V3(0.55, 0.34, 0.16);
  a.texture = atlas.image;
  return a;
}

Asset fast_food_cup(Rng& rng) {
  Asset a = object_asset("fast_food_cup", "fast food cup", true, cylinder(0.0275, 0.10, 'z'), 0.1);
  Atlas atlas;
  const cv::Rect wrap = atlas.cell(0, 0, 1, 2), lid = atlas.cell(0, 1, 2, 2), straw = atlas.cell(1, 1, 2, 2);
  fill(atlas.image, wrap, rgb(0.96, 0.96, 0.95));
  for (int x = 0; x < wrap.width; x += 32)  // red panels with yellow arches
    cv::rectangle(atlas.image, {wrap.x + x, wrap.y + 20}, {wrap.x + x + 15, wrap.y + 108}, rgb(0.85, 0.1, 0.1), cv::FILLED);
  for (int k = 0; k < 2; ++k) {
    const int cx = wrap.x + 64 + k * 128;
    cv::ellipse(atlas.image, {cx - 12, wrap.y + 80}, {12, 34}, 0, 180, 360, rgb(1.0, 0.78, 0.05), 8);
    cv::ellipse(atlas.image, {cx + 12, wrap.y + 80}, {12, 34}, 0, 180, 360, rgb(1.0, 0.78, 0.05), 8);
  }
  fill_noisy(atlas.image, lid, rgb(0.95, 0.95, 0.93), 0.03, 16, rng);
  fill(atlas.image, straw, rgb(0.95, 0.85, 0.2));
  for (int y = straw.y; y < straw.y + straw.height; y += 16)
    cv::rectangle(atlas.image, {straw.x, y}, {straw.x + straw.width, y + 6}, rgb(0.9, 0.15, 0.1), cv::FILLED);
  std::vector<V2> cup = {{0.0, 0.0}, {0.0205, 0.0}, {0.0205, 0.0}, {0.0262, 0.084}};
  std::vector<V2> lid_profile = {{0.0262, 0.084}, {0.0272, 0.085}, {0.0272, 0.089}, {0.024, 0.09},
                                 {0.022, 0.093}, {0.004, 0.094}, {0.0, 0.094}};
  a.mesh.append(lathe(cup, 24, atlas.uv(wrap)));
  a.mesh.append(lathe(lid_profile, 24, atlas.uv(lid)));
  std::vector<V3> straw_path{{0.004, 0, 0.08}, {0.008, 0.002, 0.106}};
  a.mesh.append(tube(straw_path, 8, 6, [](double) { return 0.0028; }, atlas.uv(straw)));
  a.color = V3(0.92, 0.6, 0.55);
  a.texture = atlas.image;
  return a;
}

Asset plant(Rng& rng) {
  Asset a = object_asset("plant", "plant", true, cylinder(0.0275, 0.10, 'z'), 0.25);
  Atlas atlas;
  const cv::Rect pot = atlas.cell(0, 0, 2, 2), soil = atlas.cell(1, 0, 2, 2), leaf = atlas.cell(0, 1, 2, 2),
                 leaf2 = atlas.cell(1, 1, 2, 2);
  fill_noisy(atlas.image, pot, rgb(0.75, 0.38, 0.2), 0.08, 16, rng);
  fill_noisy(atlas.image, soil, rgb(0.22, 0.14, 0.08), 0.3, 4, rng);
  for (const auto& [r, c] : {std::pair{leaf, rgb(0.2, 0.55, 0.15)}, std::pair{leaf2, rgb(0.28, 0.65, 0.2)}}) {
    fill_noisy(atlas.image, r, c, 0.1, 16, rng);
    // Midrib along v (the leaf's length) and side veins.
    cv::line(atlas.image, {r.x + r.width / 2, r.y}, {r.x + r.width / 2, r.y + r.height}, rgb(0.55, 0.8, 0.4), 3);
    for (int y = r.y + 10; y < r.y + r.height; y += 18) {
      cv::line(atlas.image, {r.x + r.width / 2, y + 10}, {r.x + 10, y}, rgb(0.4, 0.7, 0.3), 1);
      cv::line(atlas.image, {r.x + r.width / 2, y + 10}, {r.x + r.width - 10, y}, rgb(0.4, 0.7, 0.3), 1);
    }
  }
  std::vector<V2> pot_profile = {{0.0, 0.0}, {0.018, 0.0}, {0.018, 0.0}, {0.0235, 0.038}, {0.0235, 0.038},
                                 {0.0262, 0.039}, {0.0262, 0.048}, {0.0262, 0.048}, {0.0225, 0.048},
                                 {0.0222, 0.044}};
  a.mesh.append(lathe(pot_profile, 24, atlas.uv(pot)));
  a.mesh.append(disc(0.0222, 0.044, true, 24, atlas.uv(soil)));
  // Leaves: curved blades rising from the soil and arching outwards (double-sided).
  const int leaves = 8;
  for (int k = 0; k < leaves; ++k) {
    const double yaw = 2 * kPi * k / leaves + 0.2 * rng.uniform();
    const double lean = 0.12 + 0.3 * (k % 2) + 0.08 * rng.uniform();
    const double length = 0.054 - 0.012 * (k % 2) + 0.004 * rng.uniform();
    const double width = 0.013;
    SurfaceFn f = [=](double u, double v) {
      // v along the leaf from base to tip, u across it; the midrib leans out from vertical by
      // lean + curl * s^2 (integrated numerically), so the blade arches outwards.
      double rr = 0.002, z = 0.046;
      const int steps = 24;
      for (int i = 0; i < steps; ++i) {
        const double s = v * (i + 0.5) / steps;
        const double bend = lean + 0.9 * s * s;
        rr += std::sin(bend) * v * length / steps;
        z += std::cos(bend) * v * length / steps;
      }
      const double half = 0.5 * width * std::sin(kPi * std::pow(v, 0.8)) * (1 - 0.3 * v);
      const double across = (u - 0.5) * 2 * half;
      const double cup = -0.003 * std::pow(2 * (u - 0.5), 2) * std::sin(kPi * v);
      const V3 local(rr, across, z + cup);
      return V3(std::cos(yaw) * local.x() - std::sin(yaw) * local.y(), std::sin(yaw) * local.x() + std::cos(yaw) * local.y(), local.z());
    };
    const UvRect uv = atlas.uv(k % 2 ? leaf : leaf2);
    a.mesh.append(surface(4, 10, f, rect_uv(uv)));
    a.mesh.append(surface(4, 10, f, rect_uv(uv), true));
  }
  a.color = V3(0.3, 0.5, 0.2);
  a.texture = atlas.image;
  return a;
}

Asset banana(Rng& rng) {
  Asset a = object_asset("banana", "banana", true, capsule(0.017, 0.10, 'x'), 0.12);
  Atlas atlas;
  const cv::Rect peel = atlas.cell(0, 0, 1, 1);
  fill_noisy(atlas.image, peel, rgb(0.95, 0.82, 0.2), 0.06, 16, rng);
  // v runs along the banana (image rows); brown tips at both ends, ridge lines along it.
  for (int y = 0; y < 256; ++y) {
    const double t = 1.0 - y / 255.0;
    const double tip = std::max(std::exp(-std::pow(t / 0.05, 2)), std::exp(-std::pow((1 - t) / 0.07, 2)));
    const double stem = t > 0.88 ? 0.5 : 0.0;
    for (int x = 0; x < 256; ++x) {
      cv::Vec3b& px = atlas.image.at<cv::Vec3b>(y, x);
      const cv::Vec3b brown(30, 55, 75), green(60, 140, 120);
      for (int c = 0; c < 3; ++c)
        px[c] = cv::saturate_cast<uchar>(px[c] * (1 - tip - stem * (1 - tip)) + brown[c] * tip + green[c] * stem * (1 - tip));
    }
  }
  for (int k = 0; k < 5; ++k)
    cv::line(atlas.image, {k * 256 / 5, 0}, {k * 256 / 5, 255}, rgb(0.75, 0.6, 0.15), 2);
  for (int i = 0; i < 12; ++i)
    cv::circle(atlas.image, {int(rng.below(256)), 30 + int(rng.below(200))}, 2 + int(rng.below(3)), rgb(0.5, 0.35, 0.1), cv::FILLED);
  std::vector<V3> path;
  for (int k = 0; k <= 24; ++k) {
    const double t = double(k) / 24;
    const double x = -0.066 + 0.132 * t;
    path.push_back(V3(x, 0.011 * (1 - std::pow(2 * t - 1, 2)) - 0.0115, 0.017));  // footprint centred in y
  }
  a.mesh.append(tube(path, 15, 28, [](double v) {
    if (v > 0.97) return 0.0045 * std::sqrt((1 - v) / 0.03);  // closed stem end
    if (v > 0.9) return 0.0045;                                // stem
    const double t = v / 0.9;
    const double body = 0.017 * std::pow(std::sin(kPi * std::min(1.0, t)), 0.55);
    return t > 0.5 ? std::max(0.0045, body) : body;
  }, atlas.uv(peel), [](double ang) { return 1.0 + 0.05 * std::cos(5 * ang); }));
  a.color = V3(0.95, 0.82, 0.2);
  a.texture = atlas.image;
  return a;
}

Asset hamburger(Rng& rng) {
  Asset a = object_asset("hamburger", "hamburger", true, cylinder(0.0275, 0.065, 'z'), 0.15);
  Atlas atlas;
  const cv::Rect bun = atlas.cell(0, 0, 4, 2), patty = atlas.cell(1, 0, 4, 2), bun_bottom = atlas.cell(2, 0, 4, 2),
                 bun_in = atlas.cell(3, 0, 4, 2), cheese = atlas.cell(0, 1, 4, 2), lettuce = atlas.cell(1, 1, 4, 2),
                 tomato = atlas.cell(2, 1, 4, 2);
  fill_noisy(atlas.image, bun, rgb(0.8, 0.5, 0.18), 0.08, 16, rng);
  for (int i = 0; i < 40; ++i) {  // sesame seeds on the upper half of the dome texture
    const cv::Point c(bun.x + 4 + int(rng.below(bun.width - 8)), bun.y + 6 + int(rng.below(bun.height * 2 / 3)));
    cv::ellipse(atlas.image, c, {3, 2}, double(rng.below(180)), 0, 360, rgb(0.97, 0.92, 0.75), cv::FILLED);
  }
  fill_noisy(atlas.image, bun_bottom, rgb(0.82, 0.55, 0.22), 0.08, 16, rng);
  fill_noisy(atlas.image, patty, rgb(0.32, 0.18, 0.1), 0.3, 4, rng);
  fill(atlas.image, cheese, rgb(1.0, 0.75, 0.1));
  fill_noisy(atlas.image, lettuce, rgb(0.35, 0.7, 0.2), 0.2, 8, rng);
  fill_noisy(atlas.image, tomato, rgb(0.85, 0.15, 0.1), 0.1, 8, rng);
  fill_noisy(atlas.image, bun_in, rgb(0.92, 0.78, 0.55), 0.08, 8, rng);
  const double R = 0.0265;
  // Bottom bun.
  a.mesh.append(lathe(sample_profile(8, [=](double t) {
    const double ang = 0.5 * kPi * t;
    return V2(t == 0 ? 0 : R - 0.003 + 0.003 * std::sin(ang), 0.004 * (1 - std::cos(ang)) + 0.008 * t);
  }), 24, atlas.uv(bun_bottom)));
  a.mesh.append(disc(R, 0.012, true, 24, atlas.uv(bun_in)));
  // Patty with a bumpy edge.
  a.mesh.append(lathe({{R + 0.0005, 0.012}, {R + 0.001, 0.016}, {R + 0.0005, 0.021}, {0.0, 0.0215}}, 24, atlas.uv(patty),
                      [](double ang, double) { return 1.0 + 0.03 * std::sin(7 * ang) * std::cos(3 * ang); }));
  // Cheese: a square slice, corners drooping over the patty.
  a.mesh.append(sheet(0.047, 0.047, 6, 6, [](double x, double y) {
    const double d = std::max(0.0, std::hypot(x, y) - 0.021);
    return 0.0225 - 80.0 * d * d;
  }, 0.0215, atlas.uv(cheese), atlas.uv(cheese)).transform(rot(kPi / 4, V3::UnitZ())));
  // Lettuce: a wavy frilled ring.
  SurfaceFn lettuce_top = [=](double u, double v) {
    const double ang = 2 * kPi * u, r = (R + 0.003) * (1 - v);
    return V3(r * std::cos(ang), r * std::sin(ang), 0.0245 + 0.0015 * std::sin(9 * ang) * (1 - v));
  };
  a.mesh.append(surface(36, 2, lettuce_top, rect_uv(atlas.uv(lettuce))));
  a.mesh.append(surface(36, 2, [&](double u, double v) { V3 p = lettuce_top(u, v); p.z() -= 0.0015; return p; },
                        rect_uv(atlas.uv(lettuce)), true));
  // Tomato slice and the top bun dome.
  a.mesh.append(lathe({{R - 0.001, 0.0245}, {R - 0.001, 0.029}, {0.0, 0.029}}, 24, atlas.uv(tomato)));
  a.mesh.append(lathe(sample_profile(14, [=](double t) {
    const double ang = 0.5 * kPi * t;
    const double r = t >= 1 ? 0 : R * std::cos(ang) * (t < 0.15 ? 0.97 + 0.2 * t : 1.0);
    return V2(r, 0.029 + 0.033 * std::pow(std::sin(ang), 0.8));
  }), 24, atlas.uv(bun)));
  a.color = V3(0.75, 0.48, 0.2);
  a.texture = atlas.image;
  return a;
}

Asset golf_ball(Rng&) {  // no random draws: a regular dimple pattern
  Asset a = object_asset("golf_ball", "golf ball", true, sphere(0.0215), 0.046);
  Atlas atlas;
  const cv::Rect skin = atlas.cell(0, 0, 1, 1);
  fill(atlas.image, skin, rgb(0.97, 0.97, 0.96));
  // Dimples: soft grey rings on a lat-long grid (denser rows, fewer columns near the poles).
  for (int row = 0; row < 16; ++row) {
    const double lat = kPi * (row + 0.5) / 16 - kPi / 2;
    const int count = std::max(4, int(std::lround(28 * std::cos(lat))));
    for (int k = 0; k < count; ++k) {
      const int x = int((k + 0.5 * (row % 2)) * 256.0 / count);
      const int y = int((row + 0.5) * 16);
      cv::ellipse(atlas.image, {x, y}, {std::max(2, int(4 / std::max(0.25, std::cos(lat)))), 4}, 0, 0, 360,
                  rgb(0.82, 0.82, 0.82), 1, cv::LINE_AA);
    }
  }
  cv::putText(atlas.image, "TTV 1", {98, 134}, cv::FONT_HERSHEY_SIMPLEX, 0.5, rgb(0.1, 0.1, 0.12), 1, cv::LINE_AA);
  a.mesh.append(ellipsoid(V3::Constant(0.0215), 24, atlas.uv(skin, 0.0)).translate(V3(0, 0, 0.0215)));
  a.color = V3(0.95, 0.95, 0.94);
  a.texture = atlas.image;
  return a;
}

Asset sauce_bottle(Rng& rng) {
  Asset a = object_asset("sauce_bottle", "sauce bottle", true, cylinder(0.022, 0.10, 'z'), 0.12);
  Atlas atlas;
  const cv::Rect glass = atlas.cell(0, 0, 2, 2), label = atlas.cell(1, 0, 2, 2), cap = atlas.cell(0, 1, 2, 2);
  fill_noisy(atlas.image, glass, rgb(0.22, 0.08, 0.03), 0.1, 32, rng);
  fill(atlas.image, label, rgb(0.96, 0.93, 0.84));
  cv::rectangle(atlas.image, {label.x, label.y + 12}, {label.x + label.width, label.y + 24}, rgb(0.8, 0.1, 0.1), cv::FILLED);
  cv::rectangle(atlas.image, {label.x, label.y + 104}, {label.x + label.width, label.y + 116}, rgb(0.8, 0.1, 0.1), cv::FILLED);
  cv::putText(atlas.image, "SOY", {label.x + 28, label.y + 80}, cv::FONT_HERSHEY_DUPLEX, 1.2, rgb(0.1, 0.1, 0.1), 2, cv::LINE_AA);
  fill(atlas.image, cap, rgb(0.85, 0.1, 0.08));
  std::vector<V2> lower = {{0.0, 0.0}, {0.019, 0.0}, {0.021, 0.003}, {0.021, 0.02}};
  std::vector<V2> mid = {{0.021, 0.02}, {0.021, 0.052}};
  std::vector<V2> upper = sample_profile(10, [](double t) {
    return V2(0.021 - (0.021 - 0.0075) * (1 - std::cos(kPi * t)) / 2, 0.052 + 0.028 * t);
  });
  upper.push_back({0.0075, 0.086});
  std::vector<V2> cap_profile = {{0.0075, 0.086}, {0.0095, 0.086}, {0.0095, 0.086}, {0.0095, 0.099},
                                 {0.0095, 0.099}, {0.0085, 0.1}, {0.0, 0.1}};
  a.mesh.append(lathe(lower, 24, atlas.uv(glass)));
  a.mesh.append(lathe(mid, 24, atlas.uv(label)));
  a.mesh.append(lathe(upper, 24, atlas.uv(glass)));
  a.mesh.append(lathe(cap_profile, 24, atlas.uv(cap), [](double ang, double) { return 1.0 + 0.04 * std::cos(20 * ang); }));
  a.color = V3(0.3, 0.1, 0.05);
  a.texture = atlas.image;
  return a;
}

// ----- unseen objects ----------------------------------------------------------------------------

Asset travel_cup(Rng& rng) {
  Asset a = object_asset("travel_cup", "travel cup", false, cylinder(0.0225, 0.10, 'z'), 0.15);
  Atlas atlas;
  const cv::Rect steel = atlas.cell(0, 0, 2, 2), band = atlas.cell(1, 0, 2, 2), lid = atlas.cell(0, 1, 2, 2);
  fill_noisy(atlas.image, steel, rgb(0.75, 0.77, 0.8), 0.04, 4, rng);
  fill_noisy(atlas.image, band, rgb(0.05, 0.6, 0.62), 0.05, 16, rng);
  fill(atlas.image, lid, rgb(0.1, 0.1, 0.11));
  std::vector<V2> bottom = {{0.0, 0.0}, {0.0175, 0.0}, {0.0185, 0.002}, {0.0193, 0.025}};
  std::vector<V2> mid = {{0.0193, 0.025}, {0.0208, 0.065}};
  std::vector<V2> top = {{0.0208, 0.065}, {0.0221, 0.084}};
  std::vector<V2> lid_profile = {{0.0221, 0.084}, {0.0225, 0.085}, {0.0225, 0.085}, {0.0225, 0.096},
                                 {0.0225, 0.096}, {0.0195, 0.1}, {0.0, 0.1}};
  a.mesh.append(lathe(bottom, 24, atlas.uv(steel)));
  a.mesh.append(lathe(mid, 24, atlas.uv(band)));
  a.mesh.append(lathe(top, 24, atlas.uv(steel)));
  a.mesh.append(lathe(lid_profile, 24, atlas.uv(lid)));
  a.mesh.append(box({0.012, 0, 0.1005}, {0.008, 0.01, 0.002}, atlas.uv(steel), atlas.uv(steel)));  // sip tab
  a.color = V3(0.6, 0.7, 0.72);
  a.texture = atlas.image;
  return a;
}

Asset pepper(Rng& rng) {
  Asset a = object_asset("pepper", "pepper", false, cylinder(0.0275, 0.07, 'z'), 0.15);
  Atlas atlas;
  const cv::Rect skin = atlas.cell(0, 0, 1, 2), stem = atlas.cell(0, 1, 2, 2);
  fill_noisy(atlas.image, skin, rgb(0.85, 0.08, 0.05), 0.08, 32, rng);
  fill_noisy(atlas.image, stem, rgb(0.25, 0.45, 0.15), 0.15, 8, rng);
  auto profile = sample_profile(18, [](double t) {
    // Blocky bell: flat-ish bottom with lobes, straight sides, shoulders, a dimple at the stem.
    const double z = 0.064 * (0.5 - 0.5 * std::cos(kPi * t));
    double r = 0.0245 * std::pow(std::sin(kPi * std::min(1.0, t * 0.95 + 0.03)), 0.35);
    if (t > 0.9) r *= 0.5 + 0.5 * (1 - t) / 0.1;
    return V2(t == 0 || t == 1 ? 0.0 : r, z - (t > 0.9 ? 0.006 * (t - 0.9) / 0.1 : 0.0));
  });
  a.mesh.append(lathe(profile, 28, atlas.uv(skin), [](double ang, double v) {
    return 1.0 + 0.1 * std::cos(4 * ang) * std::sin(kPi * std::min(1.0, v * 1.1));
  }));
  smooth_normals(&a.mesh);
  std::vector<V3> stem_path{{0, 0, 0.054}, {0, 0, 0.062}, {0.003, 0, 0.067}, {0.007, 0, 0.069}};
  a.mesh.append(tube(stem_path, 8, 8, [](double v) { return 0.0035 * (1 - 0.3 * v) * (v > 0.95 ? 0.5 : 1.0); }, atlas.uv(stem)));
  a.mesh.append(lathe({{0.0095, 0.0565}, {0.008, 0.0575}, {0.0, 0.0585}}, 12, atlas.uv(stem),
                      [](double ang, double) { return 1.0 + 0.3 * std::cos(5 * ang); }));
  a.color = V3(0.85, 0.08, 0.05);
  a.texture = atlas.image;
  return a;
}

Asset tin_can(Rng& rng) {
  Asset a = object_asset("can", "can", false, cylinder(0.0275, 0.075, 'z'), 0.25);
  Atlas atlas;
  const cv::Rect label = atlas.cell(0, 0, 1, 2), tin = atlas.cell(0, 1, 2, 2), lid = atlas.cell(1, 1, 2, 2);
  fill(atlas.image, label, rgb(0.12, 0.45, 0.2));
  cv::rectangle(atlas.image, {label.x, label.y + 42}, {label.x + label.width, label.y + 86}, rgb(0.98, 0.85, 0.2), cv::FILLED);
  cv::putText(atlas.image, "BEANS", {label.x + 10, label.y + 74}, cv::FONT_HERSHEY_DUPLEX, 0.8, rgb(0.6, 0.1, 0.05), 2, cv::LINE_AA);
  cv::putText(atlas.image, "BEANS", {label.x + 138, label.y + 74}, cv::FONT_HERSHEY_DUPLEX, 0.8, rgb(0.6, 0.1, 0.05), 2, cv::LINE_AA);
  for (int i = 0; i < 8; ++i)
    cv::ellipse(atlas.image, {label.x + 100 + int(rng.below(20)), label.y + 15 + int(rng.below(15))}, {5, 3}, double(rng.below(180)), 0, 360,
                rgb(0.7, 0.35, 0.15), cv::FILLED);
  fill_noisy(atlas.image, tin, rgb(0.7, 0.71, 0.72), 0.04, 4, rng);
  fill_noisy(atlas.image, lid, rgb(0.68, 0.69, 0.7), 0.03, 16, rng);
  for (int r = 20; r < 60; r += 10) cv::circle(atlas.image, {lid.x + 64, lid.y + 64}, r, rgb(0.55, 0.56, 0.58), 2);
  const double R = 0.0272, H = 0.075;
  std::vector<V2> bottom = {{0.0, 0.002}, {R - 0.002, 0.002}, {R - 0.0015, 0.0}, {R, 0.002}, {R, 0.012}};
  std::vector<V2> body;
  for (int k = 0; k <= 10; ++k) body.push_back({R - 0.0008 * (k % 2), 0.012 + 0.051 * k / 10.0});
  std::vector<V2> top = {{R, 0.063}, {R, H - 0.002}, {R - 0.0015, H}, {R - 0.002, H - 0.002}};
  a.mesh.append(lathe(bottom, 24, atlas.uv(tin)));
  a.mesh.append(lathe(body, 24, atlas.uv(label)));
  a.mesh.append(lathe(top, 24, atlas.uv(tin)));
  a.mesh.append(disc(R - 0.002, H - 0.002, true, 24, atlas.uv(lid)));
  a.color = V3(0.3, 0.5, 0.25);
  a.texture = atlas.image;
  return a;
}

Asset potato(Rng& rng) {
  Asset a = object_asset("potato", "potato", false, capsule(0.02, 0.04, 'x'), 0.15);
  Atlas atlas;
  const cv::Rect skin = atlas.cell(0, 0, 1, 1);
  fill_noisy(atlas.image, skin, rgb(0.68, 0.5, 0.3), 0.15, 8, rng);
  for (int i = 0; i < 18; ++i)  // eyes and blemishes
    cv::ellipse(atlas.image, {int(rng.below(256)), int(rng.below(256))}, {2 + int(rng.below(4)), 1 + int(rng.below(3))},
                double(rng.below(180)), 0, 360, rgb(0.42, 0.28, 0.15), cv::FILLED);
  WaveNoise noise(rng, 8, 180.0);
  Part body = ellipsoid({0.02, 0.021, 0.039}, 24, atlas.uv(skin, 0.0));
  lay_along_x(body);  // long axis along x: radii (0.039, 0.02, 0.021)
  for (auto& p : body.p) {
    const double k = 1.0 + 0.06 * noise(p);
    p = V3(p.x() * k, p.y() * k, p.z() * (1.0 + 0.03 * noise(p)));
  }
  smooth_normals(&body);
  const double lowest = body.bounds().min().z();
  a.mesh.append(body.translate(V3(0, 0, -lowest)));
  a.color = V3(0.68, 0.5, 0.3);
  a.texture = atlas.image;
  return a;
}

Asset baguette(Rng& rng) {
  Asset a = object_asset("baguette", "baguette", false, cylinder(0.02, 0.14, 'x'), 0.12);
  Atlas atlas;
  const cv::Rect crust = atlas.cell(0, 0, 1, 1);
  fill_noisy(atlas.image, crust, rgb(0.8, 0.55, 0.25), 0.12, 10, rng);
  // Diagonal slashes (grigne) on the top half (u ~ 0.25 is the top after laying along x).
  for (int k = 0; k < 5; ++k) {
    const int y = 30 + k * 45;
    cv::ellipse(atlas.image, {64, y}, {26, 6}, -30, 0, 360, rgb(0.95, 0.84, 0.6), cv::FILLED);
  }
  auto profile = sample_profile(22, [](double t) {
    const double end = std::min(t, 1 - t) / 0.16;
    const double k = end < 1 ? std::pow(std::max(0.0, 1 - (1 - end) * (1 - end)), 0.6) : 1.0;
    return V2(t == 0 || t == 1 ? 0.0 : 0.0195 * (0.25 + 0.75 * k), -0.07 + 0.14 * t);
  });
  Part body = lathe(profile, 24, atlas.uv(crust, 0.0));
  lay_along_x(body);
  body.transform(scaling(1.0, 1.0, 0.85));
  smooth_normals(&body);
  a.mesh.append(body.translate(V3(0, 0, 0.0195 * 0.85)));
  a.color = V3(0.8, 0.55, 0.25);
  a.texture = atlas.image;
  return a;
}

Asset champagne_glass(Rng& rng) {
  Asset a = object_asset("champagne_glass", "champagne glass", false, cylinder(0.025, 0.10, 'z'), 0.1);
  Atlas atlas;
  const cv::Rect glass = atlas.cell(0, 0, 2, 2), wine = atlas.cell(1, 0, 2, 2), rim = atlas.cell(0, 1, 2, 2);
  fill_noisy(atlas.image, glass, rgb(0.82, 0.88, 0.92), 0.05, 16, rng);
  fill_noisy(atlas.image, wine, rgb(0.95, 0.8, 0.35), 0.06, 8, rng);
  for (int i = 0; i < 30; ++i)
    cv::circle(atlas.image, {wine.x + int(rng.below(wine.width)), wine.y + int(rng.below(wine.height))}, 1, rgb(1, 0.95, 0.75), cv::FILLED);
  fill(atlas.image, rim, rgb(0.9, 0.94, 0.97));
  // Foot, stem, then the bowl: wine-filled up to 0.085, clear glass above, rim, inner wall.
  std::vector<V2> foot = {{0.0, 0.0}, {0.023, 0.0}, {0.023, 0.0}, {0.0225, 0.002}, {0.006, 0.004}, {0.0032, 0.008},
                          {0.0028, 0.045}, {0.005, 0.05}};
  auto bowl_r = [](double z) { return 0.005 + 0.0185 * std::pow(std::min(1.0, (z - 0.05) / 0.045), 0.5); };
  std::vector<V2> filled, clear;
  for (int k = 0; k <= 8; ++k) {
    const double z = 0.05 + 0.035 * k / 8;
    filled.push_back({bowl_r(z), z});
  }
  for (int k = 0; k <= 3; ++k) {
    const double z = 0.085 + 0.015 * k / 3;
    clear.push_back({bowl_r(z), z});
  }
  clear.push_back({bowl_r(0.1) - 0.001, 0.1});
  clear.push_back({bowl_r(0.1) - 0.0012, 0.094});
  clear.push_back({bowl_r(0.085) - 0.0012, 0.085});
  a.mesh.append(lathe(foot, 24, atlas.uv(glass)));
  a.mesh.append(lathe(filled, 24, atlas.uv(wine)));
  a.mesh.append(lathe(clear, 24, atlas.uv(glass)));
  a.mesh.append(disc(bowl_r(0.085) - 0.0012, 0.085, true, 24, atlas.uv(wine)));
  a.color = V3(0.88, 0.86, 0.7);
  a.texture = atlas.image;
  return a;
}

Asset kitchen_spoon(Rng& rng) {
  Asset a = object_asset("kitchen_spoon", "kitchen spoon", false, box_shape(0.04, 0.12, 0.03), 0.06);
  Atlas atlas;
  const cv::Rect wood = atlas.cell(0, 0, 1, 2), dark = atlas.cell(0, 1, 1, 2);
  auto wood_fill = [&](const cv::Rect& r, V3 c) {
    fill_noisy(atlas.image, r, rgb(c.x(), c.y(), c.z()), 0.06, 16, rng);
    for (int y = r.y; y < r.y + r.height; y += 5 + int(rng.below(6)))
      cv::line(atlas.image, {r.x, y}, {r.x + r.width, y + int(rng.below(5)) - 2}, rgb(c.x() * 0.8, c.y() * 0.8, c.z() * 0.8), 1);
  };
  wood_fill(wood, V3(0.85, 0.66, 0.42));
  wood_fill(dark, V3(0.72, 0.52, 0.3));
  // Bowl: an outer half-ellipsoid shell, an inner concave face and a rim band.
  const V3 outer(0.0185, 0.026, 0.011), inner(0.0155, 0.0225, 0.008);
  const double rim_z = 0.011, cy = -0.032;
  auto half = [&](const V3& r, bool inside) {
    SurfaceFn f = [=](double u, double v) {
      const double ang = 2 * kPi * u, polar = 0.5 * kPi * v;  // v: bottom pole -> rim
      return V3(r.x() * std::sin(polar) * std::cos(ang), cy + r.y() * std::sin(polar) * std::sin(ang),
                rim_z - r.z() * std::cos(polar));
    };
    return surface(24, 8, f, planar_uv(atlas.uv(inside ? dark : wood), -0.02, cy - 0.03, 0.02, cy + 0.03), inside);
  };
  a.mesh.append(half(outer, false));
  a.mesh.append(half(inner, true));
  a.mesh.append(surface(24, 1, [&](double u, double v) {
    const double ang = 2 * kPi * u;
    const V3 r = (1 - v) * inner + v * outer;
    return V3(r.x() * std::cos(ang), cy + r.y() * std::sin(ang), rim_z);
  }, rect_uv(atlas.uv(wood)), true));
  std::vector<V3> handle{{0, cy + 0.022, 0.009}, {0, 0.0, 0.014}, {0, 0.058, 0.022}};
  a.mesh.append(tube(handle, 12, 14, [](double v) {
    const double end = (1 - v) / 0.05;
    return end < 1 ? 0.0052 * std::sqrt(std::max(0.0, 1 - (1 - end) * (1 - end))) : 0.0042 + 0.001 * v;
  }, atlas.uv(wood), [](double ang) { return 1.0 / std::sqrt(std::pow(std::cos(ang), 2) + std::pow(std::sin(ang) / 1.9, 2)); }));
  a.color = V3(0.82, 0.63, 0.4);
  a.texture = atlas.image;
  return a;
}

Asset onion(Rng& rng) {
  Asset a = object_asset("onion", "onion", false, sphere(0.026), 0.15);
  Atlas atlas;
  const cv::Rect skin = atlas.cell(0, 0, 1, 1);
  fill_noisy(atlas.image, skin, rgb(0.55, 0.15, 0.3), 0.08, 16, rng);
  for (int x = 0; x < 256; x += 9 + int(rng.below(7)))  // meridian lines of the dry skin
    cv::line(atlas.image, {x, 0}, {x + int(rng.below(9)) - 4, 255}, rgb(0.72, 0.35, 0.48), 2, cv::LINE_AA);
  cv::rectangle(atlas.image, {0, 0}, {255, 18}, rgb(0.75, 0.6, 0.4), cv::FILLED);      // neck (top, v=1)
  cv::rectangle(atlas.image, {0, 240}, {255, 255}, rgb(0.85, 0.78, 0.6), cv::FILLED);  // root
  auto profile = sample_profile(20, [](double t) {
    // Bulb of radius ~0.025 with a pointed neck at the top and a flattened root.
    const double polar = kPi * (t - 0.5);
    double r = 0.0255 * std::cos(polar);
    double z = 0.026 + 0.024 * std::sin(polar);
    if (t > 0.75) {
      const double s = (t - 0.75) / 0.25;
      r *= (1 - 0.5 * s);
      z += 0.008 * s * s;
    }
    if (t < 0.05) z = std::max(z, 0.0025);
    return V2(t == 0 || t == 1 ? 0.0 : r, z);
  });
  profile.front() = V2(0, 0.0025);
  a.mesh.append(lathe(profile, 30, atlas.uv(skin, 0.0)));
  std::vector<V3> neck{{0, 0, 0.056}, {0.002, 0, 0.061}};
  a.mesh.append(tube(neck, 6, 3, [](double v) { return 0.0025 * (1 - 0.7 * v); }, atlas.uv(skin, 0.0)));
  a.color = V3(0.55, 0.17, 0.3);
  a.texture = atlas.image;
  return a;
}

Asset cup(Rng& rng) {
  Asset a = object_asset("cup", "cup", false, cylinder(0.0275, 0.08, 'z'), 0.2);
  Atlas atlas;
  const cv::Rect glaze = atlas.cell(0, 0, 1, 2), inner = atlas.cell(0, 1, 2, 2), coffee = atlas.cell(1, 1, 2, 2);
  fill_noisy(atlas.image, glaze, rgb(0.2, 0.4, 0.75), 0.04, 32, rng);
  for (int x = 0; x < 256; x += 32)  // white dots band
    cv::circle(atlas.image, {glaze.x + x + 16, glaze.y + 64}, 8, rgb(0.97, 0.97, 0.97), cv::FILLED);
  fill(atlas.image, inner, rgb(0.95, 0.95, 0.93));
  fill_noisy(atlas.image, coffee, rgb(0.3, 0.17, 0.08), 0.1, 16, rng);
  const double cy = -0.0055, R = 0.0235, H = 0.078;
  std::vector<V2> outside = {{0.0, 0.0}, {R - 0.003, 0.0}, {R, 0.003}, {R, H}};
  std::vector<V2> lip = {{R, H}, {R - 0.0025, H}, {R - 0.0025, H - 0.002}, {R - 0.0025, 0.062}};
  a.mesh.append(lathe(outside, 24, atlas.uv(glaze)).translate(V3(0, cy, 0)));
  a.mesh.append(lathe(lip, 24, atlas.uv(inner)).translate(V3(0, cy, 0)));
  a.mesh.append(disc(R - 0.0025, 0.062, true, 24, atlas.uv(coffee)).translate(V3(0, cy, 0)));
  std::vector<V3> handle;
  for (int k = 0; k <= 16; ++k) {
    const double t = kPi * k / 16;
    handle.push_back(V3(0, cy + R - 0.002 + 0.013 * std::sin(t), 0.04 + 0.022 * std::cos(t)));
  }
  a.mesh.append(tube(handle, 10, 20, [](double) { return 0.0038; }, atlas.uv(glaze), [](double ang) {
    return 1.0 - 0.3 * std::pow(std::cos(ang), 2);
  }));
  a.color = V3(0.25, 0.42, 0.75);
  a.texture = atlas.image;
  return a;
}

// ----- receptacles -------------------------------------------------------------------------------

// A flat receptacle whose top texture fills the atlas (512 px) except a side strip at the bottom.
struct FlatAtlas {
  Atlas atlas{512};
  cv::Rect top{0, 0, 512, 448};
  cv::Rect side{0, 448, 512, 64};
  UvRect top_uv() const { return atlas.uv(top, 1.0); }
  UvRect side_uv() const { return atlas.uv(side, 2.0); }
};

Asset receptacle(const std::string& id, const std::string& name, bool training, CollisionShape shape, V3 color) {
  Asset a;
  a.id = id;
  a.display_name = name;
  a.training = training;
  a.shape = shape;
  a.mass_kg = 0.0;  // static
  a.friction = 1.0;
  a.color = color;
  a.visual_top_m = 0.03 - a.shape.half_extents_m().z() * 2;  // flat: nothing drawn above 3 cm
  return a;
}

Asset yellow_plate(Rng& rng) {
  // Collision: a thin disc at the plate's inner floor, so objects sit on the visible floor; the
  // visual rim rises another 7 mm.
  Asset a = receptacle("yellow_plate", "yellow plate", true, cylinder(0.085, 0.008, 'z'), V3(0.98, 0.82, 0.1));
  Atlas atlas;
  fill_noisy(atlas.image, cv::Rect(0, 0, 256, 256), rgb(0.98, 0.82, 0.1), 0.03, 32, rng);
  cv::circle(atlas.image, {128, 128}, 124, rgb(0.95, 0.72, 0.05), 3, cv::LINE_AA);
  cv::circle(atlas.image, {128, 128}, 84, rgb(0.96, 0.76, 0.08), 2, cv::LINE_AA);
  std::vector<V2> profile = {{0.0, 0.0008}, {0.05, 0.0008}, {0.051, 0.0}, {0.054, 0.0},
                             {0.056, 0.002}, {0.084, 0.0125}, {0.0855, 0.014}, {0.085, 0.015},
                             {0.0835, 0.0148}, {0.058, 0.0085}, {0.056, 0.008}, {0.0, 0.008}};
  a.mesh.append(lathe_planar(profile, 40, atlas.uv(cv::Rect(0, 0, 256, 256), 0.0), 0.086));
  a.texture = atlas.image;
  return a;
}

Asset cloth(Rng& rng) {
  Asset a = receptacle("cloth", "cloth", false, box_shape(0.17, 0.15, 0.005), V3(0.35, 0.5, 0.85));
  FlatAtlas fa;
  cv::Mat& img = fa.atlas.image;
  fill(img, fa.top, rgb(0.96, 0.96, 0.96));
  for (int k = 0; k < 512; k += 32) {  // gingham: translucent blue bands both ways
    tint(img, cv::Rect(0, k, 512, 16) & fa.top, rgb(0.16, 0.43, 0.82), 0.45);
    tint(img, cv::Rect(k, 0, 16, 448), rgb(0.16, 0.43, 0.82), 0.45);
  }
  cv::Mat noise = fractal_noise(512, 448, 2, 1, rng);
  for (int y = 0; y < 448; ++y)
    for (int x = 0; x < 512; ++x)
      for (int c = 0; c < 3; ++c)
        img.at<cv::Vec3b>(y, x)[c] = cv::saturate_cast<uchar>(img.at<cv::Vec3b>(y, x)[c] * (1 + 0.04 * noise.at<float>(y, x)));
  fill(img, fa.side, rgb(0.3, 0.45, 0.8));
  WaveNoise folds(rng, 5, 60.0);
  a.mesh.append(sheet(0.17, 0.15, 24, 20, [&](double x, double y) {
    return 0.0032 + 0.0016 * folds(V3(x, y, 0.0));
  }, 0.0, fa.top_uv(), fa.side_uv()));
  a.texture = img;
  return a;
}

Asset carpet(Rng& rng) {
  Asset a = receptacle("carpet", "carpet", false, box_shape(0.18, 0.13, 0.008), V3(0.6, 0.15, 0.15));
  FlatAtlas fa;
  cv::Mat& img = fa.atlas.image;
  fill_noisy(img, fa.top, rgb(0.62, 0.1, 0.12), 0.1, 3, rng);
  cv::rectangle(img, {24, 24}, {488, 424}, rgb(0.1, 0.12, 0.35), 26);
  cv::rectangle(img, {44, 44}, {468, 404}, rgb(0.9, 0.75, 0.4), 5);
  cv::ellipse(img, {256, 224}, {130, 95}, 0, 0, 360, rgb(0.1, 0.12, 0.35), cv::FILLED);
  cv::ellipse(img, {256, 224}, {90, 62}, 0, 0, 360, rgb(0.9, 0.75, 0.4), cv::FILLED);
  cv::ellipse(img, {256, 224}, {50, 34}, 0, 0, 360, rgb(0.62, 0.1, 0.12), cv::FILLED);
  for (int k = 0; k < 8; ++k) {
    const double ang = k * kPi / 4;
    cv::circle(img, {256 + int(150 * std::cos(ang) * 1.2), 224 + int(110 * std::sin(ang))}, 14, rgb(0.9, 0.75, 0.4), cv::FILLED);
  }
  cv::Mat noise = fractal_noise(512, 448, 2, 1, rng);  // pile
  for (int y = 0; y < 448; ++y)
    for (int x = 0; x < 512; ++x)
      for (int c = 0; c < 3; ++c)
        img.at<cv::Vec3b>(y, x)[c] = cv::saturate_cast<uchar>(img.at<cv::Vec3b>(y, x)[c] * (1 + 0.08 * noise.at<float>(y, x)));
  fill(img, fa.side, rgb(0.92, 0.88, 0.78));
  a.mesh.append(sheet(0.164, 0.13, 2, 2, [](double, double) { return 0.008; }, 0.0, fa.top_uv(), fa.side_uv()));
  // Fringes at both short ends (within the collision box's 8 mm margin).
  for (double side : {-1.0, 1.0}) {
    for (int k = 0; k < 18; ++k) {
      const double y = -0.062 + 0.124 * k / 17;
      a.mesh.append(box({side * 0.086, y, 0.0008}, {0.008, 0.0025, 0.0016}, fa.side_uv(), fa.side_uv()));
    }
  }
  a.texture = img;
  return a;
}

Asset newspaper(Rng& rng) {
  Asset a = receptacle("newspaper", "newspaper", false, box_shape(0.17, 0.13, 0.004), V3(0.85, 0.84, 0.8));
  FlatAtlas fa;
  cv::Mat& img = fa.atlas.image;
  fill_noisy(img, fa.top, rgb(0.9, 0.89, 0.85), 0.03, 32, rng);
  cv::putText(img, "THE DAILY CELL", {40, 58}, cv::FONT_HERSHEY_TRIPLEX, 1.5, rgb(0.08, 0.08, 0.08), 3, cv::LINE_AA);
  cv::line(img, {20, 74}, {492, 74}, rgb(0.1, 0.1, 0.1), 3);
  cv::putText(img, "ROBOT PLACES OBJECT", {30, 110}, cv::FONT_HERSHEY_DUPLEX, 1.0, rgb(0.1, 0.1, 0.1), 2, cv::LINE_AA);
  cv::rectangle(img, {28, 126}, {238, 270}, rgb(0.45, 0.45, 0.44), cv::FILLED);  // photo
  cv::circle(img, {110, 200}, 40, rgb(0.3, 0.3, 0.3), cv::FILLED);
  cv::rectangle(img, {150, 180}, {225, 262}, rgb(0.6, 0.6, 0.58), cv::FILLED);
  for (int col = 0; col < 4; ++col) {
    const int x0 = 20 + col * 120;
    const int y0 = col < 2 ? 282 : 126;
    text_lines(img, cv::Rect(x0, y0, 112, 430 - y0), 4, 4, rgb(0.3, 0.3, 0.3), rng);
  }
  cv::line(img, {256, 0}, {256, 447}, rgb(0.78, 0.77, 0.73), 2);  // the fold
  fill(img, fa.side, rgb(0.85, 0.84, 0.8));
  a.mesh.append(sheet(0.17, 0.13, 16, 2, [](double x, double) { return 0.0025 + 0.0015 * std::abs(x) / 0.085; }, 0.0,
                      fa.top_uv(), fa.side_uv()));
  a.texture = img;
  return a;
}

Asset sheet_metal(Rng& rng) {
  Asset a = receptacle("sheet_metal", "sheet metal", false, box_shape(0.16, 0.16, 0.003), V3(0.7, 0.72, 0.74));
  FlatAtlas fa;
  cv::Mat& img = fa.atlas.image;
  fill(img, fa.top, rgb(0.7, 0.72, 0.74));
  for (int y = 0; y < 448; ++y) {  // brushed streaks
    const double k = 1.0 + 0.05 * rng.uniform(-1.0, 1.0);
    cv::Mat row = img.row(y);
    row *= k;
  }
  for (int y = 16; y < 448; y += 32) {  // diamond tread plate
    for (int x = (y / 32) % 2 ? 32 : 16; x < 512; x += 32) {
      cv::ellipse(img, {x, y}, {10, 3}, 45, 0, 360, rgb(0.85, 0.86, 0.88), cv::FILLED, cv::LINE_AA);
      cv::ellipse(img, {x + 1, y + 2}, {10, 2}, 45, 0, 360, rgb(0.5, 0.52, 0.55), 1, cv::LINE_AA);
    }
  }
  for (const auto& c : {cv::Point(18, 18), cv::Point(494, 18), cv::Point(18, 430), cv::Point(494, 430)})
    cv::circle(img, c, 7, rgb(0.45, 0.46, 0.48), cv::FILLED, cv::LINE_AA);
  fill(img, fa.side, rgb(0.6, 0.62, 0.64));
  a.mesh.append(prism(rounded_rect(0.16, 0.16, 0.004, 2), 0.0, 0.003, fa.top_uv(), fa.side_uv()));
  a.texture = img;
  return a;
}

Asset drawing_tablet(Rng& rng) {
  Asset a = receptacle("drawing_tablet", "drawing tablet", false, box_shape(0.19, 0.14, 0.01), V3(0.1, 0.1, 0.12));
  FlatAtlas fa;
  cv::Mat& img = fa.atlas.image;
  fill_noisy(img, fa.top, rgb(0.1, 0.1, 0.11), 0.05, 32, rng);
  cv::rectangle(img, {110, 36}, {486, 412}, rgb(0.17, 0.17, 0.19), cv::FILLED);  // active area
  for (const auto& c : {cv::Point(110, 36), cv::Point(486, 36), cv::Point(110, 412), cv::Point(486, 412)}) {
    cv::line(img, c + cv::Point(-10, 0), c + cv::Point(10, 0), rgb(0.6, 0.6, 0.65), 3);
    cv::line(img, c + cv::Point(0, -10), c + cv::Point(0, 10), rgb(0.6, 0.6, 0.65), 3);
  }
  for (int k = 0; k < 4; ++k) cv::rectangle(img, {34, 80 + k * 76}, {80, 132 + k * 76}, rgb(0.28, 0.28, 0.3), cv::FILLED);
  cv::circle(img, {57, 400}, 18, rgb(0.2, 0.55, 0.95), 3, cv::LINE_AA);
  fill(img, fa.side, rgb(0.15, 0.15, 0.16));
  a.mesh.append(prism(rounded_rect(0.19, 0.14, 0.012, 5), 0.0, 0.009, fa.top_uv(), fa.side_uv()));
  a.texture = img;
  return a;
}

Asset tomato_slice(Rng& rng) {
  Asset a = receptacle("tomato_slice", "tomato slice", false, cylinder(0.07, 0.01, 'z'), V3(0.85, 0.15, 0.1));
  Atlas atlas;
  cv::Mat& img = atlas.image;
  fill(img, cv::Rect(0, 0, 256, 256), rgb(0.75, 0.08, 0.06));
  cv::circle(img, {128, 128}, 118, rgb(0.9, 0.22, 0.15), cv::FILLED, cv::LINE_AA);  // flesh
  for (int k = 0; k < 5; ++k) {  // seed chambers
    const double ang = 2 * kPi * k / 5 + 0.3;
    const cv::Point c(128 + int(62 * std::cos(ang)), 128 + int(62 * std::sin(ang)));
    cv::ellipse(img, c, {34, 22}, ang * 180 / kPi, 0, 360, rgb(0.95, 0.45, 0.3), cv::FILLED, cv::LINE_AA);
    for (int s = 0; s < 7; ++s)
      cv::ellipse(img, c + cv::Point(int(rng.below(34)) - 17, int(rng.below(20)) - 10), {4, 2}, double(rng.below(180)), 0, 360,
                  rgb(0.95, 0.85, 0.45), cv::FILLED);
  }
  cv::circle(img, {128, 128}, 22, rgb(0.97, 0.55, 0.45), cv::FILLED, cv::LINE_AA);  // core
  const double R = 0.07;
  a.mesh.append(lathe_planar({{0.0, 0.0}, {R - 0.002, 0.0}, {R, 0.002}, {R, 0.008}, {R - 0.002, 0.01}, {0.0, 0.01}}, 40,
                             atlas.uv(cv::Rect(0, 0, 256, 256), 0.0), R * 1.07));
  a.texture = img;
  return a;
}

Asset pizza(Rng& rng) {
  Asset a = receptacle("pizza", "pizza", false, cylinder(0.085, 0.012, 'z'), V3(0.85, 0.55, 0.25));
  Atlas atlas(512);
  cv::Mat& img = atlas.image;
  fill_noisy(img, cv::Rect(0, 0, 512, 512), rgb(0.82, 0.58, 0.3), 0.1, 8, rng);  // crust
  cv::circle(img, {256, 256}, 212, rgb(0.78, 0.18, 0.08), cv::FILLED, cv::LINE_AA);  // sauce
  for (int i = 0; i < 60; ++i) {  // cheese blotches
    const double r = 190 * std::sqrt(rng.uniform()), ang = 2 * kPi * rng.uniform();
    cv::ellipse(img, {256 + int(r * std::cos(ang)), 256 + int(r * std::sin(ang))}, {14 + int(rng.below(18)), 10 + int(rng.below(12))},
                double(rng.below(180)), 0, 360, rgb(0.98, 0.85, 0.45), cv::FILLED, cv::LINE_AA);
  }
  for (int i = 0; i < 14; ++i) {  // pepperoni
    const double r = 165 * std::sqrt(rng.uniform()), ang = 2 * kPi * rng.uniform();
    const cv::Point c(256 + int(r * std::cos(ang)), 256 + int(r * std::sin(ang)));
    cv::circle(img, c, 24, rgb(0.6, 0.1, 0.06), cv::FILLED, cv::LINE_AA);
    cv::circle(img, c + cv::Point(5, -5), 4, rgb(0.75, 0.25, 0.15), cv::FILLED);
  }
  for (int i = 0; i < 10; ++i) {  // basil
    const double r = 170 * std::sqrt(rng.uniform()), ang = 2 * kPi * rng.uniform();
    cv::ellipse(img, {256 + int(r * std::cos(ang)), 256 + int(r * std::sin(ang))}, {12, 6}, double(rng.below(180)), 0, 360,
                rgb(0.15, 0.5, 0.12), cv::FILLED, cv::LINE_AA);
  }
  const double R = 0.085;
  std::vector<V2> profile = {{0.0, 0.0}, {R - 0.004, 0.0}, {R, 0.004}, {R, 0.011}, {R - 0.004, 0.015},
                             {R - 0.009, 0.014}, {R - 0.012, 0.011}, {0.0, 0.011}};
  a.mesh.append(lathe_planar(profile, 40, atlas.uv(cv::Rect(0, 0, 512, 512), 0.0), R * 1.02));
  a.texture = img;
  return a;
}

Asset flat_bowl(Rng& rng) {
  // Collision: a disc up to the bowl's inner floor; the visual rim rises to 2.4 cm.
  Asset a = receptacle("flat_bowl", "flat bowl", false, cylinder(0.08, 0.012, 'z'), V3(0.2, 0.45, 0.7));
  Atlas atlas;
  cv::Mat& img = atlas.image;
  fill_noisy(img, cv::Rect(0, 0, 256, 256), rgb(0.93, 0.93, 0.9), 0.03, 32, rng);  // inner glaze
  cv::circle(img, {128, 128}, 90, rgb(0.25, 0.5, 0.75), 4, cv::LINE_AA);
  for (int k = 0; k < 12; ++k) {
    const double ang = 2 * kPi * k / 12;
    cv::circle(img, {128 + int(70 * std::cos(ang)), 128 + int(70 * std::sin(ang))}, 6, rgb(0.25, 0.5, 0.75), cv::FILLED, cv::LINE_AA);
  }
  cv::circle(img, {128, 128}, 124, rgb(0.2, 0.42, 0.7), 14);  // outer blue glaze ring (rim)
  std::vector<V2> profile = {{0.0, 0.001}, {0.045, 0.001}, {0.046, 0.0}, {0.05, 0.0}, {0.052, 0.003},
                             {0.07, 0.011}, {0.078, 0.019}, {0.081, 0.024}, {0.0795, 0.025},
                             {0.075, 0.022}, {0.064, 0.015}, {0.05, 0.0125}, {0.0, 0.012}};
  a.mesh.append(lathe_planar(profile, 40, atlas.uv(cv::Rect(0, 0, 256, 256), 0.0), 0.083));
  a.texture = img;
  return a;
}

Asset gramophone_disk(Rng& rng) {
  Asset a = receptacle("gramophone_disk", "gramophone disk", false, cylinder(0.085, 0.003, 'z'), V3(0.08, 0.08, 0.09));
  Atlas atlas(512);
  cv::Mat& img = atlas.image;
  fill(img, cv::Rect(0, 0, 512, 512), rgb(0.06, 0.06, 0.07));
  for (int r = 84; r < 252; r += 3)  // grooves
    cv::circle(img, {256, 256}, r, rng.uniform() < 0.5 ? rgb(0.11, 0.11, 0.12) : rgb(0.03, 0.03, 0.035), 1, cv::LINE_AA);
  for (int r : {140, 190})  // track gaps
    cv::circle(img, {256, 256}, r, rgb(0.16, 0.16, 0.17), 2, cv::LINE_AA);
  cv::circle(img, {256, 256}, 76, rgb(0.85, 0.15, 0.12), cv::FILLED, cv::LINE_AA);  // label
  cv::putText(img, "SIDE A", {206, 236}, cv::FONT_HERSHEY_DUPLEX, 0.8, rgb(1, 0.95, 0.85), 1, cv::LINE_AA);
  cv::putText(img, "33 1/3", {214, 300}, cv::FONT_HERSHEY_SIMPLEX, 0.7, rgb(1, 0.95, 0.85), 1, cv::LINE_AA);
  cv::circle(img, {256, 256}, 6, rgb(0.02, 0.02, 0.02), cv::FILLED);
  const double R = 0.085;
  a.mesh.append(lathe_planar({{0.0, 0.0}, {R, 0.0}, {R, 0.0}, {R, 0.003}, {R, 0.003}, {0.0, 0.003}}, 48,
                             atlas.uv(cv::Rect(0, 0, 512, 512), 0.0), R * 1.012));
  a.texture = img;
  return a;
}

Asset frying_pan(Rng& rng) {
  // Collision: a disc up to the pan's floor; the wall rises to 2.6 cm and a short handle sticks
  // out 3.5 cm (drawn only: objects rarely reach it, 7 cm layout spacing).
  Asset a = receptacle("frying_pan", "frying pan", false, cylinder(0.07, 0.007, 'z'), V3(0.15, 0.15, 0.16));
  Atlas atlas;
  cv::Mat& img = atlas.image;
  fill_noisy(img, cv::Rect(0, 0, 256, 192), rgb(0.13, 0.13, 0.14), 0.08, 4, rng);  // non-stick
  for (int r = 10; r < 90; r += 8) cv::circle(img, {128, 96}, r, rgb(0.16, 0.16, 0.17), 1, cv::LINE_AA);
  fill_noisy(img, cv::Rect(0, 192, 128, 64), rgb(0.55, 0.56, 0.58), 0.04, 8, rng);  // outside
  fill_noisy(img, cv::Rect(128, 192, 128, 64), rgb(0.08, 0.06, 0.05), 0.1, 8, rng);  // handle
  const UvRect inside = atlas.uv(cv::Rect(0, 0, 256, 192), 0.0);
  std::vector<V2> outer = {{0.0, 0.0}, {0.055, 0.0}, {0.062, 0.002}, {0.072, 0.024}, {0.074, 0.026}};
  std::vector<V2> inner = {{0.074, 0.026}, {0.071, 0.026}, {0.061, 0.0095}, {0.056, 0.007}, {0.0, 0.007}};
  a.mesh.append(lathe(outer, 48, atlas.uv(cv::Rect(0, 192, 128, 64))));
  // Inside: planar mapped so the concentric rings of the texture are centred.
  const int rows = int(inner.size()) - 1;
  a.mesh.append(surface(48, rows, [&](double u, double v) {
    const V2 rz = profile_at(inner, v);
    return V3(rz.x() * std::cos(2 * kPi * u), rz.x() * std::sin(2 * kPi * u), rz.y());
  }, [&](double, double, const V3& p) {
    return inside.at(0.5 + p.x() / (2.0 * 0.075) * 0.75, 0.5 + p.y() / (2.0 * 0.075));
  }));
  a.visual_margin_m = 0.036;
  std::vector<V3> handle{{0.068, 0, 0.018}, {0.09, 0, 0.021}, {0.105, 0, 0.023}};
  a.mesh.append(tube(handle, 10, 8, [](double v) {
    const double end = (1 - v) / 0.12;
    return end < 1 ? 0.0055 * std::sqrt(std::max(0.0, 1 - (1 - end) * (1 - end))) : 0.0055;
  }, atlas.uv(cv::Rect(128, 192, 128, 64)), [](double ang) { return 1.0 - 0.35 * std::pow(std::sin(ang), 2); }));
  a.texture = img;
  return a;
}

Asset mouse_pad(Rng&) {  // no random draws: a printed graphic
  Asset a = receptacle("mouse_pad", "mouse pad", false, box_shape(0.18, 0.15, 0.004), V3(0.15, 0.2, 0.45));
  FlatAtlas fa;
  cv::Mat& img = fa.atlas.image;
  // A printed sunset-and-waves graphic.
  for (int y = 0; y < 448; ++y) {
    const double t = y / 447.0;
    cv::line(img, {0, y}, {511, y}, rgb(0.95 - 0.7 * t, 0.45 - 0.2 * t, 0.3 + 0.35 * t));
  }
  cv::circle(img, {330, 170}, 70, rgb(1.0, 0.85, 0.3), cv::FILLED, cv::LINE_AA);
  for (int k = 0; k < 5; ++k) {
    std::vector<cv::Point> wave;
    for (int x = 0; x <= 512; x += 8) wave.push_back({x, 260 + k * 34 + int(10 * std::sin(x / 40.0 + k))});
    wave.push_back({512, 448});
    wave.push_back({0, 448});
    cv::fillPoly(img, std::vector<std::vector<cv::Point>>{wave}, rgb(0.1 + 0.04 * k, 0.3 + 0.05 * k, 0.6 - 0.05 * k), cv::LINE_AA);
  }
  cv::rectangle(img, {6, 6}, {505, 441}, rgb(0.1, 0.1, 0.12), 4);  // stitched edge
  fill(img, fa.side, rgb(0.1, 0.1, 0.12));
  a.mesh.append(prism(rounded_rect(0.18, 0.15, 0.015, 6), 0.0, 0.0035, fa.top_uv(), fa.side_uv()));
  a.texture = img;
  return a;
}

void wood_texture(cv::Mat& img, const cv::Rect& r, V3 colour, double ring_px, Rng& rng, bool planks = false);

Asset cutting_board(Rng& rng) {
  Asset a = receptacle("cutting_board", "cutting board", false, box_shape(0.19, 0.13, 0.015), V3(0.8, 0.6, 0.38));
  FlatAtlas fa;
  cv::Mat& img = fa.atlas.image;
  wood_texture(img, fa.top, V3(0.82, 0.62, 0.38), 9, rng);
  cv::rectangle(img, {20, 20}, {491, 427}, rgb(0.68, 0.48, 0.28), 5, cv::LINE_AA);  // juice groove
  cv::circle(img, {470, 224}, 16, rgb(0.2, 0.13, 0.08), cv::FILLED, cv::LINE_AA);   // hanging hole
  wood_texture(img, fa.side, V3(0.72, 0.52, 0.3), 4, rng);
  a.mesh.append(prism(rounded_rect(0.19, 0.13, 0.012, 5), 0.0, 0.014, fa.top_uv(), fa.side_uv()));
  a.texture = img;
  return a;
}

Asset chess_board(Rng& rng) {
  Asset a = receptacle("chess_board", "chess board", false, box_shape(0.16, 0.16, 0.012), V3(0.55, 0.4, 0.25));
  FlatAtlas fa;
  cv::Mat& img = fa.atlas.image;
  // The top is 512 x 448 px for a square board: draw square, the planar map stretches it back.
  cv::Mat square(512, 512, CV_8UC3);
  wood_texture(square, cv::Rect(0, 0, 512, 512), V3(0.4, 0.25, 0.13), 6, rng);
  const int border = 32, cell = (512 - 2 * border) / 8;
  for (int y = 0; y < 8; ++y)
    for (int x = 0; x < 8; ++x)
      cv::rectangle(square, {border + x * cell, border + y * cell}, {border + (x + 1) * cell - 1, border + (y + 1) * cell - 1},
                    (x + y) % 2 ? rgb(0.25, 0.14, 0.07) : rgb(0.93, 0.85, 0.68), cv::FILLED);
  cv::rectangle(square, {border - 3, border - 3}, {512 - border + 2, 512 - border + 2}, rgb(0.15, 0.08, 0.04), 3);
  cv::resize(square, img(fa.top), fa.top.size(), 0, 0, cv::INTER_AREA);
  wood_texture(img, fa.side, V3(0.4, 0.25, 0.13), 4, rng);
  a.mesh.append(prism(rounded_rect(0.16, 0.16, 0.002, 2), 0.0, 0.012, fa.top_uv(), fa.side_uv()));
  a.texture = img;
  return a;
}

Asset manhole_cover(Rng& rng) {
  Asset a = receptacle("manhole_cover", "manhole cover", false, cylinder(0.08, 0.008, 'z'), V3(0.25, 0.25, 0.26));
  Atlas atlas(512);
  cv::Mat& img = atlas.image;
  fill_noisy(img, cv::Rect(0, 0, 512, 512), rgb(0.28, 0.27, 0.27), 0.12, 6, rng);
  for (int r = 230; r > 150; r -= 26) cv::circle(img, {256, 256}, r, rgb(0.18, 0.18, 0.18), 6, cv::LINE_AA);
  for (int k = -4; k <= 4; ++k) {  // grid of raised bars in the centre
    cv::line(img, {256 + k * 30, 256 - 130}, {256 + k * 30, 256 + 130}, rgb(0.38, 0.37, 0.36), 5, cv::LINE_AA);
    cv::line(img, {256 - 130, 256 + k * 30}, {256 + 130, 256 + k * 30}, rgb(0.38, 0.37, 0.36), 5, cv::LINE_AA);
  }
  cv::circle(img, {256, 256}, 148, rgb(0.18, 0.18, 0.18), 8, cv::LINE_AA);
  cv::rectangle(img, {150, 228}, {362, 284}, rgb(0.28, 0.27, 0.27), cv::FILLED);
  cv::putText(img, "SEWER", {160, 275}, cv::FONT_HERSHEY_TRIPLEX, 1.7, rgb(0.42, 0.41, 0.4), 3, cv::LINE_AA);
  const double R = 0.08;
  a.mesh.append(lathe_planar({{0.0, 0.0}, {R, 0.0}, {R, 0.0}, {R, 0.007}, {R - 0.002, 0.008}, {0.0, 0.008}}, 40,
                             atlas.uv(cv::Rect(0, 0, 512, 512), 0.0), R * 1.04));
  a.texture = img;
  return a;
}

Asset envelope(Rng& rng) {
  Asset a = receptacle("envelope", "envelope", false, box_shape(0.17, 0.13, 0.003), V3(0.92, 0.88, 0.8));
  FlatAtlas fa;
  cv::Mat& img = fa.atlas.image;
  fill_noisy(img, fa.top, rgb(0.93, 0.89, 0.8), 0.02, 32, rng);
  cv::line(img, {0, 0}, {256, 250}, rgb(0.78, 0.74, 0.66), 2, cv::LINE_AA);  // back flap folds
  cv::line(img, {511, 0}, {256, 250}, rgb(0.78, 0.74, 0.66), 2, cv::LINE_AA);
  cv::line(img, {0, 447}, {200, 230}, rgb(0.82, 0.78, 0.7), 2, cv::LINE_AA);
  cv::line(img, {511, 447}, {312, 230}, rgb(0.82, 0.78, 0.7), 2, cv::LINE_AA);
  cv::rectangle(img, {406, 24}, {486, 120}, rgb(0.2, 0.45, 0.8), cv::FILLED);  // stamp
  cv::rectangle(img, {406, 24}, {486, 120}, rgb(0.98, 0.98, 0.98), 3);
  cv::circle(img, {446, 70}, 22, rgb(0.95, 0.8, 0.2), cv::FILLED, cv::LINE_AA);
  cv::circle(img, {390, 90}, 36, rgb(0.3, 0.3, 0.35), 2, cv::LINE_AA);  // postmark
  text_lines(img, cv::Rect(150, 290, 230, 90), 6, 14, rgb(0.15, 0.15, 0.3), rng);
  fill(img, fa.side, rgb(0.9, 0.86, 0.78));
  a.mesh.append(prism(rounded_rect(0.17, 0.13, 0.002, 2), 0.0, 0.0025, fa.top_uv(), fa.side_uv()));
  a.texture = img;
  return a;
}

Asset notepad(Rng& rng) {
  Asset a = receptacle("notepad", "notepad", false, box_shape(0.14, 0.18, 0.01), V3(0.97, 0.93, 0.55));
  FlatAtlas fa;
  cv::Mat& img = fa.atlas.image;
  fill_noisy(img, fa.top, rgb(0.98, 0.94, 0.6), 0.02, 32, rng);
  for (int y = 70; y < 440; y += 18) cv::line(img, {0, y}, {511, y}, rgb(0.55, 0.7, 0.9), 2);  // rules
  cv::line(img, {90, 40}, {90, 447}, rgb(0.9, 0.3, 0.3), 2);                                    // margin
  for (int x = 30; x < 500; x += 32) cv::circle(img, {x, 24}, 7, rgb(0.25, 0.25, 0.28), cv::FILLED, cv::LINE_AA);
  text_lines(img, cv::Rect(100, 86, 300, 60), 5, 13, rgb(0.15, 0.2, 0.6), rng);  // handwriting
  fill(img, fa.side, rgb(0.95, 0.95, 0.92));
  a.mesh.append(prism(rounded_rect(0.14, 0.176, 0.003, 2), 0.0, 0.009, fa.top_uv(), fa.side_uv()));
  // Spiral binding: wire loops over the top edge (+y).
  for (int k = 0; k < 14; ++k) {
    const double x = -0.062 + 0.124 * k / 13;
    std::vector<V3> loop;
    for (int s = 0; s <= 12; ++s) {
      const double t = kPi * 1.3 * s / 12 - 0.15 * kPi;
      loop.push_back(V3(x, 0.082 + 0.0055 * std::cos(t), 0.0055 + 0.0055 * std::sin(t)));
    }
    a.mesh.append(tube(loop, 5, 8, [](double) { return 0.0009; }, fa.side_uv()));
  }
  a.texture = img;
  return a;
}

// ----- tables and overlays ---------------------------------------------------------------------

// Wood grain along x: growth rings (a sine across y, gently warped by low-frequency noise), long
// fine streaks along the grain, per-plank tone and seams; tileable.
void wood_texture(cv::Mat& img, const cv::Rect& r, V3 colour, double ring_px, Rng& rng, bool planks) {
  cv::Mat warp = fractal_noise(r.width, r.height, r.width / 2.0, 2, rng);
  cv::Mat streaks = periodic_noise(r.width, r.height, r.width / 6.0, 1.5, rng);
  cv::Mat knots = periodic_noise(r.width, r.height, r.width / 12.0, r.height / 24.0, rng);
  const int plank_count = 4;
  std::vector<double> plank_shift(plank_count), plank_tone(plank_count);
  for (int k = 0; k < plank_count; ++k) {
    plank_shift[k] = rng.uniform(0, 100);
    plank_tone[k] = rng.uniform(-0.07, 0.07);
  }
  // An integer ring count over the height keeps the texture periodic.
  const double rings = std::max(1.0, std::round(r.height / ring_px));
  for (int y = 0; y < r.height; ++y) {
    for (int x = 0; x < r.width; ++x) {
      const int plank = planks ? (y * plank_count) / r.height : 0;
      const double phase = 2 * kPi * rings * y / r.height + 1.6 * warp.at<float>(y, x) +
                           0.8 * std::max(0.0, double(knots.at<float>(y, x)) - 0.5) + (planks ? plank_shift[plank] : 0.0);
      const double ring = 0.5 + 0.5 * std::sin(phase);
      double k = 0.8 + 0.2 * ring * ring + 0.05 * streaks.at<float>(y, x) + (planks ? plank_tone[plank] : 0.0);
      if (planks && (y * plank_count) % r.height < plank_count * 2) k *= 0.6;  // seams
      cv::Vec3b& px = img.at<cv::Vec3b>(r.y + y, r.x + x);
      px = cv::Vec3b(cv::saturate_cast<uchar>(255 * colour.z() * k), cv::saturate_cast<uchar>(255 * colour.y() * k),
                     cv::saturate_cast<uchar>(255 * colour.x() * k));
    }
  }
}

struct TextureAsset {
  std::string id;
  bool training = true;
  cv::Mat image;
};

// Modulates a flat colour by periodic noise (speckle, stone, fabric).
cv::Mat speckled(int size, V3 colour, double amplitude, double cell_px, int octaves, Rng& rng) {
  cv::Mat noise = fractal_noise(size, size, cell_px, octaves, rng);
  cv::Mat img(size, size, CV_8UC3);
  for (int y = 0; y < size; ++y)
    for (int x = 0; x < size; ++x) {
      const double k = 1.0 + amplitude * noise.at<float>(y, x);
      img.at<cv::Vec3b>(y, x) = cv::Vec3b(cv::saturate_cast<uchar>(255 * colour.z() * k),
                                          cv::saturate_cast<uchar>(255 * colour.y() * k),
                                          cv::saturate_cast<uchar>(255 * colour.x() * k));
    }
  return img;
}

// Woven fabric: alternating warp/weft threads with per-thread tone.
cv::Mat fabric(int size, V3 warp, V3 weft, int thread_px, Rng& rng) {
  cv::Mat img(size, size, CV_8UC3);
  const int threads = size / thread_px;
  std::vector<double> tone_x(threads), tone_y(threads);
  for (int k = 0; k < threads; ++k) {
    tone_x[k] = rng.uniform(-0.08, 0.08);
    tone_y[k] = rng.uniform(-0.08, 0.08);
  }
  for (int y = 0; y < size; ++y)
    for (int x = 0; x < size; ++x) {
      const int tx = x / thread_px, ty = y / thread_px;
      const bool over = (tx + ty) % 2 == 0;
      const double along = over ? (x % thread_px) / double(thread_px) : (y % thread_px) / double(thread_px);
      const double shade = 0.85 + 0.15 * std::sin(kPi * along);
      const V3 c = over ? warp * (1 + tone_y[ty]) : weft * (1 + tone_x[tx]);
      img.at<cv::Vec3b>(y, x) = cv::Vec3b(cv::saturate_cast<uchar>(255 * c.z() * shade),
                                          cv::saturate_cast<uchar>(255 * c.y() * shade),
                                          cv::saturate_cast<uchar>(255 * c.x() * shade));
    }
  return img;
}

std::vector<TextureAsset> make_tables(Rng& rng) {
  std::vector<TextureAsset> out;
  const int S = 256;
  auto wood = [&](const std::string& id, V3 c, double ring, bool planks) {
    cv::Mat img(S, S, CV_8UC3);
    wood_texture(img, cv::Rect(0, 0, S, S), c, ring, rng, planks);
    out.push_back({id, true, img});
  };
  wood("wood_oak", V3(0.72, 0.55, 0.34), 10, true);
  wood("wood_walnut", V3(0.42, 0.28, 0.18), 8, true);
  wood("wood_pine", V3(0.88, 0.72, 0.48), 14, false);
  wood("wood_cherry", V3(0.62, 0.32, 0.2), 9, true);
  wood("wood_birch_plywood", V3(0.9, 0.82, 0.66), 20, false);
  out.push_back({"laminate_white", true, speckled(S, V3(0.9, 0.9, 0.88), 0.03, 16, 3, rng)});
  out.push_back({"laminate_grey", true, speckled(S, V3(0.55, 0.56, 0.58), 0.05, 4, 3, rng)});
  {
    cv::Mat img = speckled(S, V3(0.85, 0.8, 0.7), 0.04, 32, 3, rng);
    for (int i = 0; i < 500; ++i)  // terrazzo-like speckle
      cv::circle(img, {int(rng.below(S)), int(rng.below(S))}, 1, rng.uniform() < 0.5 ? rgb(0.55, 0.5, 0.45) : rgb(0.95, 0.93, 0.9), cv::FILLED);
    out.push_back({"laminate_beige_speckle", true, img});
  }
  out.push_back({"fabric_denim", true, fabric(S, V3(0.2, 0.3, 0.55), V3(0.75, 0.78, 0.85), 4, rng)});
  out.push_back({"fabric_red_felt", true, speckled(S, V3(0.7, 0.12, 0.12), 0.1, 2, 2, rng)});
  out.push_back({"fabric_linen", true, fabric(S, V3(0.85, 0.8, 0.7), V3(0.8, 0.75, 0.64), 4, rng)});
  out.push_back({"fabric_grey_wool", true, fabric(S, V3(0.45, 0.45, 0.47), V3(0.5, 0.5, 0.52), 8, rng)});
  {
    cv::Mat img = speckled(S, V3(0.92, 0.92, 0.9), 0.03, 16, 2, rng);
    for (int k = 0; k <= S; k += S / 4) {  // 4x4 ceramic tiles with grout, periodic
      cv::line(img, {k, 0}, {k, S}, rgb(0.6, 0.6, 0.58), 4);
      cv::line(img, {0, k}, {S, k}, rgb(0.6, 0.6, 0.58), 4);
    }
    out.push_back({"tile_ceramic", true, img});
  }
  {
    cv::Mat img = speckled(S, V3(0.72, 0.55, 0.36), 0.18, 3, 2, rng);
    out.push_back({"cork", true, img});
  }
  out.push_back({"concrete", true, speckled(S, V3(0.6, 0.6, 0.58), 0.12, 12, 4, rng)});
  out.push_back({"leather_brown", true, speckled(S, V3(0.45, 0.25, 0.14), 0.1, 6, 3, rng)});
  // Unseen tables.
  {
    cv::Mat img = speckled(S, V3(0.72, 0.82, 0.84), 0.02, 64, 2, rng);
    for (int k = 0; k < 3; ++k)  // reflection streaks
      cv::line(img, {k * 90, 0}, {k * 90 + 60, S}, rgb(0.86, 0.93, 0.95), 10, cv::LINE_AA);
    out.push_back({"glass", false, img});
  }
  out.push_back({"green", false, speckled(S, V3(0.15, 0.5, 0.22), 0.05, 8, 3, rng)});
  out.push_back({"pink", false, speckled(S, V3(0.93, 0.6, 0.72), 0.04, 16, 3, rng)});
  {
    cv::Mat img = speckled(S, V3(0.5, 0.48, 0.46), 0.2, 8, 4, rng);
    for (int i = 0; i < 900; ++i)  // granite grains
      cv::circle(img, {int(rng.below(S)), int(rng.below(S))}, 1,
                 rng.uniform() < 0.5 ? rgb(0.15, 0.14, 0.14) : rgb(0.85, 0.82, 0.8), cv::FILLED);
    out.push_back({"stone", false, img});
  }
  {
    cv::Mat img(S, S, CV_8UC3);
    wood_texture(img, cv::Rect(0, 0, S, S), V3(0.35, 0.16, 0.1), 12, rng, true);  // polished mahogany
    out.push_back({"dining", false, img});
  }
  return out;
}

std::vector<TextureAsset> make_overlays(Rng& rng) {
  std::vector<TextureAsset> out;
  const int S = 256;
  auto colour = [&](int i) {
    static const V3 palette[] = {{0.95, 0.1, 0.1}, {0.1, 0.6, 0.95}, {0.98, 0.85, 0.1}, {0.1, 0.8, 0.3},
                                 {0.85, 0.2, 0.85}, {1.0, 0.5, 0.0}, {0.05, 0.05, 0.05}, {1.0, 1.0, 1.0}};
    const V3 c = palette[i % 8];
    return rgb(c.x(), c.y(), c.z());
  };
  auto stripes = [&](const std::string& id, double angle_deg, int period, int a, int b) {
    cv::Mat img(S, S, CV_8UC3);
    const double ca = std::cos(angle_deg * kPi / 180), sa = std::sin(angle_deg * kPi / 180);
    for (int y = 0; y < S; ++y)
      for (int x = 0; x < S; ++x) {
        const double t = x * ca + y * sa;
        const cv::Scalar c = (int(std::floor(t / period)) % 2 == 0) ? colour(a) : colour(b);
        img.at<cv::Vec3b>(y, x) = cv::Vec3b(uchar(c[0]), uchar(c[1]), uchar(c[2]));
      }
    out.push_back({id, true, img});
  };
  stripes("stripes_red_white", 0, 16, 0, 7);
  stripes("stripes_blue_yellow", 45, 12, 1, 2);
  stripes("stripes_green_magenta", 90, 20, 3, 4);
  stripes("stripes_orange_black", 135, 10, 5, 6);
  auto checker = [&](const std::string& id, int cell, int a, int b) {
    cv::Mat img(S, S, CV_8UC3);
    for (int y = 0; y < S; y += cell)
      for (int x = 0; x < S; x += cell)
        cv::rectangle(img, {x, y}, {x + cell - 1, y + cell - 1}, ((x / cell + y / cell) % 2) ? colour(a) : colour(b), cv::FILLED);
    out.push_back({id, true, img});
  };
  checker("checker_black_white", 32, 6, 7);
  checker("checker_red_blue", 16, 0, 1);
  checker("checker_yellow_green", 24, 2, 3);
  auto noise_rgb = [&](const std::string& id, double cell) {
    cv::Mat img(S, S, CV_8UC3);
    cv::Mat ch[3] = {fractal_noise(S, S, cell, 2, rng), fractal_noise(S, S, cell, 2, rng), fractal_noise(S, S, cell, 2, rng)};
    for (int y = 0; y < S; ++y)
      for (int x = 0; x < S; ++x)
        for (int c = 0; c < 3; ++c)  // posterised to 4 levels a channel: colourful, high contrast
          img.at<cv::Vec3b>(y, x)[c] = uchar(85 * std::clamp(int(std::floor(2.0 + 3.0 * ch[c].at<float>(y, x))), 0, 3));
    out.push_back({id, true, img});
  };
  noise_rgb("noise_colour_fine", 8);
  noise_rgb("noise_colour_coarse", 24);
  {
    cv::Mat img(S, S, CV_8UC3);  // binary noise
    cv::Mat n = periodic_noise(S, S, 6, rng);
    for (int y = 0; y < S; ++y)
      for (int x = 0; x < S; ++x) img.at<cv::Vec3b>(y, x) = n.at<float>(y, x) > 0 ? cv::Vec3b(255, 255, 255) : cv::Vec3b(0, 0, 0);
    out.push_back({"noise_binary", true, img});
  }
  auto blobs = [&](const std::string& id, int count, int rmin, int rmax, int bg) {
    cv::Mat img(S, S, CV_8UC3, colour(bg));
    for (int i = 0; i < count; ++i)
      cv::circle(img, {int(rng.below(S)), int(rng.below(S))}, rmin + int(rng.below(rmax - rmin)), colour(int(rng.below(8))),
                 cv::FILLED);
    out.push_back({id, true, img});
  };
  blobs("blobs_large", 25, 20, 50, 7);
  blobs("dots_small", 300, 3, 9, 6);
  {
    cv::Mat img(S, S, CV_8UC3);  // concentric rings
    for (int r = 182; r > 0; r -= 12) cv::circle(img, {128, 128}, r, colour((r / 12) % 6), cv::FILLED);
    out.push_back({"rings", true, img});
  }
  {
    cv::Mat img(S, S, CV_8UC3, colour(7));  // zigzag
    for (int k = -1; k < 12; ++k) {
      std::vector<cv::Point> zig;
      for (int x = 0; x <= S; x += 16) zig.push_back({x, k * 24 + ((x / 16) % 2 ? 12 : 0)});
      cv::polylines(img, zig, false, colour(k % 6), 7);
    }
    out.push_back({"zigzag", true, img});
  }
  {
    cv::Mat img(S, S, CV_8UC3);  // plaid
    img = colour(1);
    for (int k = 0; k < S; k += 64) {
      tint(img, cv::Rect(0, k, S, 24), colour(0), 0.5);
      tint(img, cv::Rect(k, 0, 24, S), colour(2), 0.5);
      cv::line(img, {0, k + 40}, {S, k + 40}, colour(7), 2);
      cv::line(img, {k + 40, 0}, {k + 40, S}, colour(7), 2);
    }
    out.push_back({"plaid", true, img});
  }
  {
    cv::Mat img(S, S, CV_8UC3);  // hue sweep
    cv::Mat hsv(S, S, CV_8UC3);
    for (int y = 0; y < S; ++y)
      for (int x = 0; x < S; ++x) hsv.at<cv::Vec3b>(y, x) = cv::Vec3b(uchar((x * 180 / S + y / 4) % 180), 255, 255);
    cv::cvtColor(hsv, img, cv::COLOR_HSV2BGR);
    out.push_back({"rainbow", true, img});
  }
  return out;
}

// ------------------------------------------------------------------------------------------------
// Catalog writing and checks.

std::string num(double x) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.4g", x);
  return buf;
}

std::string shape_yaml(const CollisionShape& s) {
  switch (s.kind) {
    case CollisionShape::Kind::Box:
      return "{kind: box, size_m: [" + num(s.box_size_m.x()) + ", " + num(s.box_size_m.y()) + ", " + num(s.box_size_m.z()) + "]}";
    case CollisionShape::Kind::Sphere:
      return "{kind: sphere, radius_m: " + num(s.radius_m) + "}";
    case CollisionShape::Kind::Cylinder:
    case CollisionShape::Kind::Capsule:
      return std::string("{kind: ") + (s.kind == CollisionShape::Kind::Cylinder ? "cylinder" : "capsule") +
             ", radius_m: " + num(s.radius_m) + ", length_m: " + num(s.length_m) + ", axis: " + s.axis + "}";
  }
  return "";
}

// The physical envelope the grasping is tuned for (see assets/README.md); violations are bugs.
void check_object_envelope(const Asset& a) {
  auto fail = [&](const std::string& what) { throw std::runtime_error("object '" + a.id + "': " + what); };
  const CollisionShape& s = a.shape;
  auto in = [](double x, double lo, double hi) { return x >= lo - 1e-9 && x <= hi + 1e-9; };
  if (!in(a.mass_kg, 0.03, 0.3)) fail("mass outside 0.03-0.3 kg");
  const Eigen::Vector3d h = s.half_extents_m();
  if (2 * std::min(h.x(), h.y()) > 0.055 + 1e-9) fail("narrow horizontal width > 0.055 m");
  switch (s.kind) {
    case CollisionShape::Kind::Cylinder:
      if (s.axis == 'z') {
        if (!in(s.radius_m, 0.02, 0.03) || !in(s.length_m, 0.06, 0.10)) fail("standing cylinder outside r 0.02-0.03, h 0.06-0.10");
      } else if (!in(s.radius_m, 0.015, 0.025) || !in(s.length_m, 0.08, 0.14)) {
        fail("lying cylinder outside r 0.015-0.025, length 0.08-0.14");
      }
      break;
    case CollisionShape::Kind::Box:
      if (!in(s.box_size_m.x(), 0.03, 0.05) || !in(s.box_size_m.y(), 0.04, 0.12) || !in(s.box_size_m.z(), 0.03, 0.08))
        fail("box outside 0.03-0.05 x 0.04-0.12 x 0.03-0.08");
      break;
    case CollisionShape::Kind::Sphere:
      if (!in(s.radius_m, 0.02, 0.028)) fail("sphere radius outside 0.02-0.028");
      break;
    case CollisionShape::Kind::Capsule:
      if (!in(s.radius_m, 0.015, 0.02)) fail("capsule radius outside 0.015-0.02");
      break;
  }
}

void check_receptacle_envelope(const Asset& a) {
  const Eigen::Vector3d h = a.shape.half_extents_m();
  const double lo = 2 * std::min(h.x(), h.y()), hi = 2 * std::max(h.x(), h.y());
  if (lo < 0.13 - 1e-9 || hi > 0.19 + 1e-9)
    throw std::runtime_error("receptacle '" + a.id + "': footprint outside 0.13-0.19 m");
  if (2 * h.z() < 0.003 - 1e-9 || 2 * h.z() > 0.03 + 1e-9)
    throw std::runtime_error("receptacle '" + a.id + "': top outside 0.3-3 cm");
}

// Re-centres the table-frame mesh on the collision primitive and checks that it fits: footprint
// within `margin_m` of the primitive, resting on the table.
Part centred_mesh(const Asset& a, double margin_xy_m, double margin_top_m) {
  Part mesh = a.mesh;
  const Eigen::Vector3d h = a.shape.half_extents_m();
  mesh.translate(V3(0, 0, -h.z()));
  const Eigen::AlignedBox3d b = mesh.bounds();
  auto fail = [&](const std::string& what) {
    std::ostringstream out;
    out << "asset '" << a.id << "': visual mesh " << what << " (bounds " << b.min().transpose() << " .. "
        << b.max().transpose() << ", half extents " << h.transpose() << ")";
    throw std::runtime_error(out.str());
  };
  for (int i = 0; i < 2; ++i)
    if (b.min()[i] < -h[i] - margin_xy_m || b.max()[i] > h[i] + margin_xy_m) fail("exceeds the footprint margin");
  if (b.max().z() > h.z() + margin_top_m) fail("too tall for the primitive");
  if (std::abs(b.min().z() + h.z()) > 0.0025) fail("does not rest on the table");
  return mesh;
}

}  // namespace

int main(int argc, char** argv) {
  fs::path out_dir;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if (arg == "--out" && i + 1 < argc) {
      out_dir = argv[++i];
    } else if (arg == "--help" || arg == "-h") {
      std::cout << "usage: ttvla-make-assets --out DIR\n"
                   "Writes the procedural asset set (OBJ meshes, PNG textures) and DIR/catalog.yaml.\n";
      return 0;
    } else {
      std::cerr << "ttvla-make-assets: unknown argument '" << arg << "' (see --help)\n";
      return 2;
    }
  }
  if (out_dir.empty()) {
    std::cerr << "ttvla-make-assets: --out DIR is required\n";
    return 2;
  }
  try {
    for (const char* sub : {"objects", "receptacles", "tables", "overlays"}) fs::create_directories(out_dir / sub);
    Rng root(kSeed);
    // One forked stream per asset: adding or changing one asset leaves the others' bytes alone.
    uint64_t salt = 1;
    auto next = [&]() { return root.fork(salt++); };
    std::vector<std::function<Asset(Rng&)>> object_makers = {
        carrot, kitchen_shovel, bread, plastic_bottle, soda_can, zucchini, ketchup_bottle, watering_can,
        pipe, toy_bear, fast_food_cup, plant, banana, hamburger, golf_ball, sauce_bottle,
        travel_cup, pepper, tin_can, potato, baguette, champagne_glass, kitchen_spoon, onion, cup};
    std::vector<std::function<Asset(Rng&)>> receptacle_makers = {
        yellow_plate, cloth, carpet, newspaper, sheet_metal, drawing_tablet, tomato_slice, pizza, flat_bowl,
        gramophone_disk, frying_pan, mouse_pad, cutting_board, chess_board, manhole_cover, envelope, notepad};

    std::ostringstream yaml;
    yaml << "# ttvla asset catalog: format in assets/README.md.\n"
            "# Generated by ttvla-make-assets (tools/make_assets.cpp); paths are relative to this file.\n"
            "version: 1\n";
    size_t total_triangles = 0;
    auto write_asset = [&](const Asset& a, const std::string& folder, bool is_object) {
      const fs::path mesh_rel = fs::path(folder) / (a.id + ".obj"), tex_rel = fs::path(folder) / (a.id + ".png");
      const Part mesh = centred_mesh(a, a.visual_margin_m, a.visual_top_m);
      const size_t triangles = write_obj(mesh, out_dir / mesh_rel, a.display_name);
      total_triangles += triangles;
      // Painted at 256-512 px for clean shapes, stored smaller: an object covers at most ~60 px
      // of a 640x480 frame (128 px atlas), a receptacle ~150 px (256 px), and the files stay small.
      cv::Mat texture = a.texture;
      const int stored_px = is_object ? 128 : 256;
      if (texture.cols > stored_px)
        cv::resize(a.texture, texture, cv::Size(stored_px, stored_px * texture.rows / texture.cols), 0, 0, cv::INTER_AREA);
      write_png(texture, out_dir / tex_rel);
      yaml << "  - id: " << a.id << "\n    display_name: " << a.display_name << "\n    set: "
           << (a.training ? "training" : "unseen") << "\n    mesh: " << mesh_rel.generic_string() << "\n    texture: "
           << tex_rel.generic_string() << "\n    color: [" << num(a.color.x()) << ", " << num(a.color.y()) << ", "
           << num(a.color.z()) << "]\n";
      if (is_object) yaml << "    mass_kg: " << num(a.mass_kg) << "\n";
      yaml << "    friction: " << num(a.friction) << "\n    shape: " << shape_yaml(a.shape) << "\n";
      std::cout << folder << "/" << a.id << ": " << triangles << " triangles\n";
    };
    yaml << "objects:\n";
    for (const auto& make : object_makers) {
      Rng rng = next();
      const Asset a = make(rng);
      check_object_envelope(a);
      write_asset(a, "objects", true);
    }
    yaml << "receptacles:\n";
    for (const auto& make : receptacle_makers) {
      Rng rng = next();
      const Asset a = make(rng);
      check_receptacle_envelope(a);
      write_asset(a, "receptacles", false);
    }
    yaml << "tables:\n";
    {
      Rng rng = next();
      for (const auto& t : make_tables(rng)) {
        write_png(t.image, out_dir / "tables" / (t.id + ".png"));
        yaml << "  - {id: " << t.id << ", set: " << (t.training ? "training" : "unseen") << ", texture: tables/" << t.id
             << ".png}\n";
      }
    }
    yaml << "overlay_textures:\n";
    {
      Rng rng = next();
      for (const auto& t : make_overlays(rng)) {
        write_png(t.image, out_dir / "overlays" / (t.id + ".png"));
        yaml << "  - {id: " << t.id << ", texture: overlays/" << t.id << ".png}\n";
      }
    }
    {
      std::ofstream file(out_dir / "catalog.yaml", std::ios::binary);
      file << yaml.str();
    }
    // The catalog must load with the same validation the simulator applies.
    const auto catalog = ttvla::sim::load_catalog((out_dir / "catalog.yaml").string());
    std::cout << "wrote " << catalog.objects.size() << " objects, " << catalog.receptacles.size() << " receptacles, "
              << catalog.tables.size() << " tables, " << catalog.overlay_textures.size() << " overlays ("
              << total_triangles << " triangles) to " << out_dir.string() << "\n";
  } catch (const std::exception& e) {
    std::cerr << "ttvla-make-assets: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
