// The synthetic world's ray tracer and shading (host/synthetic_scene.h): ray–object and
// ray–ground intersection through the ego-centred grid, albedo patterns, Lambert shading with
// the drive's sun, fog and sky; the camera rays and the renderers.
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <exception>

#include "host/output_file.h"
#include "host/synthetic_scene.h"
#include "host/synthetic_scene_impl.h"

namespace dtrt {

using namespace synth;

namespace {

constexpr double kMean[3] = {0.485, 0.456, 0.406};
constexpr double kStd[3] = {0.229, 0.224, 0.225};
constexpr double kHorizon[3] = {0.80, 0.85, 0.90};
constexpr double kZenith[3] = {0.30, 0.50, 0.85};
constexpr double kFogDistance = 150.0;  // metres at which fog is half the colour
constexpr double kMaxGroundDistance = 1e5;
constexpr double kEps = 1e-9;
constexpr uint32_t kMaxSide = 16384;

struct Hit {
  double t;
  double n[3];     // surface normal, ego frame
  double local[3];  // hit point in the object's frame (box axes; relative to the centre)
};

bool hit_box(const SceneObject& b, const double o[3], const double d[3], Hit* h) {
  // Into the box frame: rotate by −yaw about z.
  const double c = b.cos_yaw, s = b.sin_yaw;
  const double px = o[0] - b.center[0], py = o[1] - b.center[1], pz = o[2] - b.center[2];
  const double lo[3] = {c * px + s * py, -s * px + c * py, pz};
  const double ld[3] = {c * d[0] + s * d[1], -s * d[0] + c * d[1], d[2]};
  double tmin = -1e300, tmax = 1e300, sign = 0;
  int axis = -1;
  for (int a = 0; a < 3; ++a) {
    if (ld[a] == 0.0) {
      if (lo[a] < -b.half[a] || lo[a] > b.half[a]) return false;
      continue;
    }
    double t1 = (-b.half[a] - lo[a]) / ld[a], t2 = (b.half[a] - lo[a]) / ld[a], sg = -1.0;
    if (t1 > t2) {
      const double tmp = t1;
      t1 = t2, t2 = tmp, sg = 1.0;
    }
    if (t1 > tmin) tmin = t1, axis = a, sign = sg;
    if (t2 < tmax) tmax = t2;
  }
  if (axis < 0 || tmax < tmin || tmin <= kEps) return false;
  h->t = tmin;
  double nl[3] = {0, 0, 0};
  nl[axis] = sign;
  h->n[0] = c * nl[0] - s * nl[1], h->n[1] = s * nl[0] + c * nl[1], h->n[2] = nl[2];
  for (int a = 0; a < 3; ++a) h->local[a] = lo[a] + tmin * ld[a];
  return true;
}

bool hit_cylinder(const SceneObject& cy, const double o[3], const double d[3], Hit* h) {
  const double r = cy.half[0], z0 = cy.center[2] - cy.half[2], z1 = cy.center[2] + cy.half[2];
  const double ox = o[0] - cy.center[0], oy = o[1] - cy.center[1];
  bool hit = false;
  double best = 1e300;
  const double a = d[0] * d[0] + d[1] * d[1];
  if (a > 0.0) {
    const double b = 2.0 * (ox * d[0] + oy * d[1]), cc = ox * ox + oy * oy - r * r;
    const double disc = b * b - 4.0 * a * cc;
    if (disc >= 0.0) {
      const double t = (-b - std::sqrt(disc)) / (2.0 * a), z = o[2] + t * d[2];
      if (t > kEps && z >= z0 && z <= z1) {
        best = t, hit = true;
        h->n[0] = (ox + t * d[0]) / r, h->n[1] = (oy + t * d[1]) / r, h->n[2] = 0.0;
      }
    }
  }
  if (d[2] != 0.0) {  // the cap facing the ray
    const double zc = d[2] < 0 ? z1 : z0, t = (zc - o[2]) / d[2];
    const double px = ox + t * d[0], py = oy + t * d[1];
    if (t > kEps && t < best && px * px + py * py <= r * r) {
      best = t, hit = true;
      h->n[0] = h->n[1] = 0.0, h->n[2] = d[2] < 0 ? 1.0 : -1.0;
    }
  }
  if (!hit) return false;
  h->t = best;
  h->local[0] = ox + best * d[0], h->local[1] = oy + best * d[1], h->local[2] = o[2] + best * d[2] - z0;
  return true;
}

bool hit_sphere(const SceneObject& sp, const double o[3], const double d[3], Hit* h) {
  const double r = sp.half[0];
  const double p[3] = {o[0] - sp.center[0], o[1] - sp.center[1], o[2] - sp.center[2]};
  const double b = p[0] * d[0] + p[1] * d[1] + p[2] * d[2];
  const double c = p[0] * p[0] + p[1] * p[1] + p[2] * p[2] - r * r;
  const double disc = b * b - c;
  if (disc < 0.0) return false;
  const double t = -b - std::sqrt(disc);
  if (t <= kEps) return false;
  h->t = t;
  for (int a = 0; a < 3; ++a) h->local[a] = p[a] + t * d[a], h->n[a] = h->local[a] / r;
  return true;
}

bool hit_object(const SceneObject& ob, const double o[3], const double d[3], Hit* h) {
  switch (ob.kind) {
    case SceneObject::kBox: return hit_box(ob, o, d, h);
    case SceneObject::kCylinder: return hit_cylinder(ob, o, d, h);
    default: return hit_sphere(ob, o, d, h);
  }
}

// Nearest object hit with t < *best, walking the grid cells the ray's xy projection crosses.
int trace_objects(const SyntheticScene& sc, const double o[3], const double d[3], double* best, Hit* out) {
  const int n = kSceneGridCells;
  const double gx = (o[0] + kSceneGridHalf) / kCell, gy = (o[1] + kSceneGridHalf) / kCell;
  int cx = static_cast<int>(std::floor(gx)), cy = static_cast<int>(std::floor(gy));
  if (cx < 0 || cy < 0 || cx >= n || cy >= n || sc.cell_start.size() != static_cast<size_t>(n) * n + 1) {
    // Outside the grid (a far-away camera): every object.
    int found = -1;
    for (size_t i = 0; i < sc.objects.size(); ++i) {
      Hit h;
      if (hit_object(sc.objects[i], o, d, &h) && h.t < *best) *best = h.t, *out = h, found = static_cast<int>(i);
    }
    return found;
  }
  const int sx = d[0] > 0 ? 1 : -1, sy = d[1] > 0 ? 1 : -1;
  const double inf = 1e300;
  double tdx = d[0] != 0.0 ? kCell / std::fabs(d[0]) : inf, tdy = d[1] != 0.0 ? kCell / std::fabs(d[1]) : inf;
  double tx = d[0] != 0.0 ? ((d[0] > 0 ? cx + 1 - gx : gx - cx) * kCell) / std::fabs(d[0]) : inf;
  double ty = d[1] != 0.0 ? ((d[1] > 0 ? cy + 1 - gy : gy - cy) * kCell) / std::fabs(d[1]) : inf;
  int found = -1;
  while (cx >= 0 && cy >= 0 && cx < n && cy < n) {
    const size_t cell = static_cast<size_t>(cy) * n + cx;
    for (uint32_t k = sc.cell_start[cell]; k < sc.cell_start[cell + 1]; ++k) {
      const int i = sc.cell_items[k];
      Hit h;
      if (hit_object(sc.objects[static_cast<size_t>(i)], o, d, &h) && h.t < *best) *best = h.t, *out = h, found = i;
    }
    const double t_exit = tx < ty ? tx : ty;
    if (*best <= t_exit || t_exit >= inf) break;
    if (tx < ty) tx += tdx, cx += sx;
    else ty += tdy, cy += sy;
  }
  return found;
}

// The ground hit along (o, d): the z = kerb plane on sidewalks, z = 0 elsewhere, and the
// kerb's vertical faces between them (found by bisection). False when the ray rises.
bool trace_ground(const SyntheticScene& sc, const double o[3], const double d[3], double* t_out, double n[3],
                  GroundInfo* g) {
  if (!(d[2] < 0.0) || o[2] <= 0.0) return false;
  const double kerb = sc.drive.kerb_height;
  auto at = [&](double t) { return ground_at(sc, o[0] + t * d[0], o[1] + t * d[1]); };
  n[0] = n[1] = 0.0, n[2] = 1.0;
  double t_top = 0.0;
  if (o[2] > kerb) {
    t_top = (kerb - o[2]) / d[2];
    if (t_top > kMaxGroundDistance) return false;
    *g = at(t_top);
    if (g->cls == kClsSidewalk) {
      *t_out = t_top;
      return true;
    }
  }
  const double t0 = -o[2] / d[2];
  if (t0 > kMaxGroundDistance) return false;
  *g = at(t0);
  if (g->cls != kClsSidewalk) {
    *t_out = t0;
    return true;
  }
  // Between t_top (not sidewalk) and t0 (under a sidewalk) the ray entered the kerb's face.
  double lo = t_top, hi = t0;
  for (int it = 0; it < 48; ++it) {
    const double mid = 0.5 * (lo + hi);
    if (at(mid).cls == kClsSidewalk) hi = mid;
    else lo = mid;
  }
  *t_out = hi;
  *g = at(hi);
  // Face normal: horizontal, against the ray.
  const double h = std::sqrt(d[0] * d[0] + d[1] * d[1]);
  n[0] = h > 0 ? -d[0] / h : 0.0, n[1] = h > 0 ? -d[1] / h : 0.0, n[2] = 0.0;
  return true;
}

// ---------------------------------------------------------------------------------------
// Shading

double value_noise(uint64_t seed, double x, double y, double scale) {
  return hash01(seed, static_cast<int64_t>(std::floor(x * scale)), static_cast<int64_t>(std::floor(y * scale)));
}

void ground_albedo(const SyntheticScene& sc, const GroundInfo& g, double xw, double yw, double rgb[3]) {
  const DriveParams& d = sc.drive;
  const uint64_t seed = d.seed;
  const double nz = value_noise(seed ^ 0x60ull, xw, yw, 2.0) - 0.5;
  switch (g.cls) {
    case kClsDriveableSurface: {
      const double a = d.asphalt + 0.05 * nz;
      rgb[0] = rgb[1] = rgb[2] = a;
      const CrossSection c = cross_section(d);
      const double l = g.l, dash_on = frac(g.s / 9.0) < 0.35;
      const bool centre = std::fabs(l - 0.5 * d.lane_width) < 0.12;
      bool white = std::fabs(l - c.lane_right) < 0.1 || std::fabs(l - c.lane_left) < 0.1;
      for (int k = 1; k <= d.lanes_right; ++k)
        white = white || (dash_on && std::fabs(l + (k - 0.5) * d.lane_width) < 0.08);
      for (int k = 2; k <= d.lanes_left; ++k)
        white = white || (dash_on && std::fabs(l - (k - 0.5) * d.lane_width) < 0.08);
      if (centre) rgb[0] = 0.90, rgb[1] = 0.75, rgb[2] = 0.20;
      else if (white) rgb[0] = rgb[1] = rgb[2] = 0.92;
      else if (l < c.lane_right || l > c.lane_left) rgb[0] = rgb[1] = rgb[2] = a * 0.88;  // parking strip
      return;
    }
    case kClsSidewalk: {
      const bool grout = frac(g.s) < 0.06 || frac(g.l) < 0.06;
      const double v = grout ? 0.45 : 0.62 + 0.04 * nz;
      rgb[0] = v, rgb[1] = v * 0.98, rgb[2] = v * 0.95;
      return;
    }
    case kClsOtherFlat: rgb[0] = 0.55 + 0.08 * nz, rgb[1] = 0.47 + 0.06 * nz, rgb[2] = 0.36; return;
    default: {  // terrain: grass, a 2 m checker and noise
      const double c = std::floor(xw * 0.5) + std::floor(yw * 0.5);
      const bool dark = c - 2.0 * std::floor(c * 0.5) > 0.5;
      rgb[0] = (dark ? 0.30 : 0.42) + 0.06 * nz, rgb[1] = (dark ? 0.50 : 0.60) + 0.06 * nz, rgb[2] = dark ? 0.22 : 0.28;
    }
  }
}

void object_albedo(const SceneObject& ob, const Hit& h, uint64_t seed, double rgb[3]) {
  for (int c = 0; c < 3; ++c) rgb[c] = ob.rgb[c];
  const bool vertical = std::fabs(h.n[2]) < 0.5;
  switch (ob.pattern) {
    case kWindows: {  // a grid of windows on the walls (buildings, buses)
      if (!vertical) { for (int c = 0; c < 3; ++c) rgb[c] *= 0.7; return; }
      const double u = std::fabs(h.n[0]) > std::fabs(h.n[1]) ? h.local[1] : h.local[0];
      const double z = h.local[2] + ob.half[2];
      const double per = ob.cls == kClsBus ? 1.4 : 2.6, fl = ob.cls == kClsBus ? 10.0 : 3.0;
      const bool win = frac(u / per) > 0.3 && frac(z / fl) > (ob.cls == kClsBus ? 0.0 : 0.35) && z > 1.0 &&
                       (ob.cls != kClsBus || (z > 1.2 && z < 2.6));
      if (win) rgb[0] = 0.18, rgb[1] = 0.22, rgb[2] = 0.30;
      return;
    }
    case kGlass:
      if (vertical) rgb[0] = 0.10, rgb[1] = 0.12, rgb[2] = 0.16;
      return;
    case kStripes:
      if (frac((h.local[0] + h.local[1] + h.local[2]) / 0.6) < 0.5) rgb[0] = rgb[1] = rgb[2] = 0.92;
      return;
    case kConeBands:
      if (h.local[2] > 0.3 && h.local[2] < 0.45) rgb[0] = rgb[1] = rgb[2] = 0.95;
      return;
    case kClothes:
      if (h.local[2] < 0.85) rgb[0] = 0.15, rgb[1] = 0.16, rgb[2] = 0.22;
      else if (h.local[2] > 2.0 * ob.half[2] - 0.25) rgb[0] = 0.85, rgb[1] = 0.66, rgb[2] = 0.52;  // head
      return;
    case kFoliage: {
      const double v = 0.75 + 0.5 * hash01(seed ^ 0xF011ull, static_cast<int64_t>(std::floor(h.local[0] * 3.0)),
                                           static_cast<int64_t>(std::floor((h.local[1] + h.local[2] * 7.0) * 3.0)));
      for (int c = 0; c < 3; ++c) rgb[c] *= v;
      return;
    }
    default: return;
  }
}

void apply_fog(double t, double rgb[3]) {
  const double f = t / (t + kFogDistance);
  for (int c = 0; c < 3; ++c) rgb[c] = rgb[c] * (1.0 - f) + kHorizon[c] * f;
}

void shade(const SyntheticScene& sc, const double n[3], double rgb[3]) {
  const DriveParams& d = sc.drive;
  // The sun is fixed in the world: rotate it into the ego frame.
  const double sx = sc.ego_cos * d.sun[0] + sc.ego_sin * d.sun[1], sy = -sc.ego_sin * d.sun[0] + sc.ego_cos * d.sun[1];
  double lam = n[0] * sx + n[1] * sy + n[2] * d.sun[2];
  if (lam < 0.0) lam = 0.0;
  const double k = d.ambient + (1.0 - d.ambient) * lam;
  for (int c = 0; c < 3; ++c) rgb[c] *= k;
}

// Per-camera ray generator shared by camera_pixel_ray and the renderers, so that all of
// them produce exactly the same rays.
struct RayGen {
  double kinv[9];
  double R[9];
  double origin[3];

  bool init(const RigCamera& cam, uint32_t img_h, uint32_t img_w) {
    if (cam.width == 0 || cam.height == 0 || img_h == 0 || img_w == 0) return false;
    const double sx = static_cast<double>(img_w) / cam.width, sy = static_cast<double>(img_h) / cam.height;
    double k[9];
    for (int i = 0; i < 3; ++i) {
      k[i] = cam.K[i] * sx;
      k[3 + i] = cam.K[3 + i] * sy;
      k[6 + i] = cam.K[6 + i];
    }
    const double c00 = k[4] * k[8] - k[5] * k[7], c01 = k[5] * k[6] - k[3] * k[8], c02 = k[3] * k[7] - k[4] * k[6];
    const double det = k[0] * c00 + k[1] * c01 + k[2] * c02;
    if (!std::isfinite(det) || std::fabs(det) < 1e-300) return false;
    const double id = 1.0 / det;
    kinv[0] = c00 * id;
    kinv[1] = (k[2] * k[7] - k[1] * k[8]) * id;
    kinv[2] = (k[1] * k[5] - k[2] * k[4]) * id;
    kinv[3] = c01 * id;
    kinv[4] = (k[0] * k[8] - k[2] * k[6]) * id;
    kinv[5] = (k[2] * k[3] - k[0] * k[5]) * id;
    kinv[6] = c02 * id;
    kinv[7] = (k[1] * k[6] - k[0] * k[7]) * id;
    kinv[8] = (k[0] * k[4] - k[1] * k[3]) * id;

    const double* q = cam.rotation;
    const double qn = std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
    if (!(qn > 1e-6) || !std::isfinite(qn)) return false;
    const double w = q[0] / qn, x = q[1] / qn, y = q[2] / qn, z = q[3] / qn;
    R[0] = 1 - 2 * (y * y + z * z), R[1] = 2 * (x * y - w * z), R[2] = 2 * (x * z + w * y);
    R[3] = 2 * (x * y + w * z), R[4] = 1 - 2 * (x * x + z * z), R[5] = 2 * (y * z - w * x);
    R[6] = 2 * (x * z - w * y), R[7] = 2 * (y * z + w * x), R[8] = 1 - 2 * (x * x + y * y);
    for (int i = 0; i < 3; ++i) origin[i] = cam.translation[i];
    return true;
  }

  void ray(double px, double py, double o[3], double d[3]) const {
    double c[3];
    for (int i = 0; i < 3; ++i) c[i] = kinv[3 * i] * px + kinv[3 * i + 1] * py + kinv[3 * i + 2];
    double e[3];
    for (int i = 0; i < 3; ++i) e[i] = R[3 * i] * c[0] + R[3 * i + 1] * c[1] + R[3 * i + 2] * c[2];
    const double n = std::sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2]);
    for (int i = 0; i < 3; ++i) {
      d[i] = e[i] / n;
      o[i] = origin[i];
    }
  }
  void axis(double a[3]) const { a[0] = R[2], a[1] = R[5], a[2] = R[8]; }
};

}  // namespace

RayHit trace_synthetic_ray(const SyntheticScene& scene, const double origin[3], const double dir[3]) {
  RayHit h;
  double d[3];
  const double dn = std::sqrt(dir[0] * dir[0] + dir[1] * dir[1] + dir[2] * dir[2]);
  if (!(dn > 0.0) || !std::isfinite(dn)) {
    for (int c = 0; c < 3; ++c) h.rgb[c] = kHorizon[c];
    return h;
  }
  for (int i = 0; i < 3; ++i) d[i] = dir[i] / dn;
  const double* o = origin;
  double best = 1e300, gn[3];
  GroundInfo g;
  const bool ground = trace_ground(scene, o, d, &best, gn, &g);
  Hit oh;
  const int obj = trace_objects(scene, o, d, &best, &oh);
  if (obj < 0 && !ground) {
    const double up = d[2] > 0.0 ? std::sqrt(d[2]) : 0.0;
    for (int c = 0; c < 3; ++c) h.rgb[c] = kHorizon[c] * (1.0 - up) + kZenith[c] * up;
    return h;
  }
  h.t = best;
  for (int k = 0; k < 3; ++k) h.point[k] = o[k] + best * d[k];
  if (obj >= 0) {
    const SceneObject& ob = scene.objects[static_cast<size_t>(obj)];
    h.kind = RayHit::kObject;
    h.object = obj;
    h.cls = ob.cls;
    object_albedo(ob, oh, scene.drive.seed, h.rgb);
    shade(scene, oh.n, h.rgb);
  } else {
    h.kind = RayHit::kGround;
    h.cls = g.cls;
    double xw, yw;
    ego_to_world(scene, h.point[0], h.point[1], &xw, &yw);
    ground_albedo(scene, g, xw, yw, h.rgb);
    shade(scene, gn, h.rgb);
  }
  apply_fog(best, h.rgb);
  return h;
}

Status camera_pixel_ray(const RigCamera& cam, uint32_t img_h, uint32_t img_w, double px, double py,
                        double origin[3], double dir[3], double axis[3]) {
  if (!origin || !dir) return make_status(StatusCode::kInvalidArgument, "camera_pixel_ray: null output");
  RayGen g;
  if (!g.init(cam, img_h, img_w))
    return make_status(StatusCode::kBadRig, "camera_pixel_ray: degenerate camera or image size");
  g.ray(px, py, origin, dir);
  if (axis) g.axis(axis);
  return Status::Ok();
}

Status render_synthetic_frames(const Rig& rig, uint32_t img_h, uint32_t img_w, uint64_t seed, float* out) {
  if (!out) return make_status(StatusCode::kInvalidArgument, "render_synthetic_frames: null output");
  if (img_h == 0 || img_w == 0 || img_h > kMaxSide || img_w > kMaxSide)
    return make_status(StatusCode::kInvalidArgument, "render_synthetic_frames: image size %ux%u out of range",
                       img_w, img_h);
  DTRT_RETURN_IF_ERROR(validate_rig(rig));
  try {
    SceneSpec spec;
    spec.seed = seed;
    const SyntheticScene scene = make_synthetic_scene(spec);
    const size_t plane = static_cast<size_t>(img_h) * img_w;
    for (uint32_t c = 0; c < rig.n_cams; ++c) {
      RayGen g;
      if (!g.init(rig.cams[c], img_h, img_w))
        return make_status(StatusCode::kBadRig, "camera %u: degenerate intrinsics", c);
      float* img = out + static_cast<size_t>(c) * 3 * plane;
      for (uint32_t v = 0; v < img_h; ++v) {
        for (uint32_t u = 0; u < img_w; ++u) {
          double o[3], d[3];
          g.ray(u + 0.5, v + 0.5, o, d);
          const RayHit h = trace_synthetic_ray(scene, o, d);
          const size_t at = static_cast<size_t>(v) * img_w + u;
          for (int ch = 0; ch < 3; ++ch)
            img[static_cast<size_t>(ch) * plane + at] = static_cast<float>((h.rgb[ch] - kMean[ch]) / kStd[ch]);
        }
      }
    }
    return Status::Ok();
  } catch (const std::exception& e) {
    return make_status(StatusCode::kInternal, "render_synthetic_frames: %s", e.what());
  }
}

Status render_synthetic_camera_rgb8(const SyntheticScene& scene, const RigCamera& cam, uint32_t img_h,
                                    uint32_t img_w, uint8_t* rgb, size_t stride) {
  if (!rgb) return make_status(StatusCode::kInvalidArgument, "render_synthetic_camera_rgb8: null output");
  if (img_h == 0 || img_w == 0 || img_h > kMaxSide || img_w > kMaxSide || stride < 3u * img_w)
    return make_status(StatusCode::kInvalidArgument, "render_synthetic_camera_rgb8: image %ux%u, stride %zu", img_w,
                       img_h, stride);
  RayGen g;
  if (!g.init(cam, img_h, img_w)) return make_status(StatusCode::kBadRig, "camera %s: degenerate intrinsics", cam.name);
  for (uint32_t v = 0; v < img_h; ++v) {
    uint8_t* row = rgb + static_cast<size_t>(v) * stride;
    for (uint32_t u = 0; u < img_w; ++u) {
      double o[3], d[3];
      g.ray(u + 0.5, v + 0.5, o, d);
      const RayHit h = trace_synthetic_ray(scene, o, d);
      for (int ch = 0; ch < 3; ++ch) {
        double x = h.rgb[ch];
        if (!(x > 0.0)) x = 0.0;
        if (x > 1.0) x = 1.0;
        row[3 * u + static_cast<uint32_t>(ch)] = static_cast<uint8_t>(std::floor(x * 255.0 + 0.5));
      }
    }
  }
  return Status::Ok();
}

namespace {
unsigned char to_byte(float v, int ch) {
  double x = static_cast<double>(v) * kStd[ch] + kMean[ch];
  if (!(x > 0.0)) x = 0.0;  // also NaN
  if (x > 1.0) x = 1.0;
  return static_cast<unsigned char>(std::floor(x * 255.0 + 0.5));
}
}  // namespace

Status write_ppm_tiled(const std::string& path, const float* frames, uint32_t n_cams, uint32_t img_h,
                       uint32_t img_w, uint32_t per_row) {
  if (!frames || n_cams == 0 || img_h == 0 || img_w == 0 || per_row == 0 || img_h > kMaxSide ||
      img_w > kMaxSide || n_cams > 64)
    return make_status(StatusCode::kInvalidArgument, "write_ppm: bad arguments");
  const uint32_t cols = n_cams < per_row ? n_cams : per_row;
  const uint32_t rows = (n_cams + cols - 1) / cols;
  const size_t W = static_cast<size_t>(cols) * img_w, H = static_cast<size_t>(rows) * img_h;
  const size_t plane = static_cast<size_t>(img_h) * img_w;
  try {
    std::vector<unsigned char> pix(W * H * 3, 0);
    for (uint32_t c = 0; c < n_cams; ++c) {
      const float* img = frames + static_cast<size_t>(c) * 3 * plane;
      const size_t x0 = static_cast<size_t>(c % cols) * img_w, y0 = static_cast<size_t>(c / cols) * img_h;
      for (uint32_t v = 0; v < img_h; ++v)
        for (uint32_t u = 0; u < img_w; ++u)
          for (int ch = 0; ch < 3; ++ch)
            pix[((y0 + v) * W + x0 + u) * 3 + static_cast<size_t>(ch)] =
                to_byte(img[static_cast<size_t>(ch) * plane + static_cast<size_t>(v) * img_w + u], ch);
    }
    const std::string header = "P6\n" + std::to_string(W) + " " + std::to_string(H) + "\n255\n";
    return write_whole_file(path, [&](int fd) {
      return write_all_fd(fd, header.data(), header.size()) && write_all_fd(fd, pix.data(), pix.size());
    });
  } catch (const std::exception& e) {
    return make_status(StatusCode::kInternal, "write_ppm: %s", e.what());
  }
}

Status write_ppm(const std::string& path, const float* image_chw, uint32_t img_h, uint32_t img_w) {
  return write_ppm_tiled(path, image_chw, 1, img_h, img_w, 1);
}

}  // namespace dtrt
