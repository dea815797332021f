#include "sand/synth/tabletop.hpp"

#include <algorithm>
#include <cmath>

#include "noise.hpp"

namespace sand::synth {

namespace {

constexpr double kPi = 3.14159265358979323846;

// --- procedural textures (value noise: noise.hpp) ----------------------------------------------

double linear_to_srgb(double c) {
  c = std::clamp(c, 0.0, 1.0);
  return c <= 0.0031308 ? 12.92 * c : 1.055 * std::pow(c, 1 / 2.4) - 0.055;
}

template <class F>
Texture make_texture(int size, F&& linear_rgb) {
  Texture t;
  t.width = t.height = size;
  t.rgba.resize(static_cast<size_t>(size) * size * 4);
  for (int y = 0; y < size; ++y)
    for (int x = 0; x < size; ++x) {
      const glm::dvec3 c = linear_rgb((x + 0.5) / size, (y + 0.5) / size);
      uint8_t* px = &t.rgba[(static_cast<size_t>(y) * size + x) * 4];
      for (int k = 0; k < 3; ++k) px[k] = static_cast<uint8_t>(std::lround(255 * linear_to_srgb(c[k])));
      px[3] = 255;
    }
  return t;
}

glm::dvec3 random_tint(Rng& rng, glm::dvec3 base, double spread) {
  return glm::clamp(base * glm::dvec3(std::exp(spread * rng.gaussian()), std::exp(spread * rng.gaussian()),
                                      std::exp(spread * rng.gaussian())),
                    0.0, 1.0);
}

// Planks along s, each with its own tone and offset; grain as long streaks along s (noise
// stretched 64:1) with slowly wandering growth lines and a few darker seams between planks.
Texture wood_texture(Rng& rng, int size) {
  static const glm::dvec3 woods[] = {{0.40, 0.22, 0.10}, {0.55, 0.35, 0.18}, {0.28, 0.15, 0.07}, {0.62, 0.45, 0.28}};
  const glm::dvec3 base = random_tint(rng, woods[rng.uniform_int(0, 3)], 0.08);
  const int planks = rng.uniform_int(5, 9);
  const Noise n{rng.next()};
  const double lines = rng.uniform(8, 20);  // growth lines per plank
  return make_texture(size, [&](double s, double t) {
    const int plank = static_cast<int>(t * planks);
    const double tone = 0.85 + 0.3 * n.lattice(plank, 7, 1 << 20);
    const double local = t * planks - plank;  // across the plank, [0, 1)
    // Lines drift by about one spacing along the plank: nearly straight, as on sawn boards.
    const double wander = 1.2 * n.value(s, t, 2, 4 * planks) + 0.3 * n.value(s, t, 8, 16 * planks);
    const double ring = 0.5 + 0.5 * std::cos(2 * kPi * (local * lines + wander));
    const double streak = n.value(s, t, 4, 256) * 0.6 + n.value(s, t, 8, 512) * 0.4;
    const double seam = std::min(local, 1 - local) * size / planks < 1.5 ? 0.55 : 1.0;
    const double shade = tone * (0.82 + 0.18 * std::pow(ring, 4)) * (0.8 + 0.4 * streak) * seam;
    return base * shade;
  });
}

// Plain laminate / painted board: a tint with faint mottling.
Texture plain_texture(Rng& rng, int size, glm::dvec3 base, double mottle) {
  const Noise n{rng.next()};
  return make_texture(size, [&](double s, double t) { return base * (1 - mottle + 2 * mottle * n.fbm(s, t, 8, 5)); });
}

Texture tiles_texture(Rng& rng, int size) {
  const glm::dvec3 base = random_tint(rng, {0.55, 0.52, 0.48}, 0.15);
  const Noise n{rng.next()};
  const int tiles = 4;
  return make_texture(size, [&](double s, double t) {
    const double fs = s * tiles, ft = t * tiles;
    const bool grout = std::abs(fs - std::round(fs)) < 0.02 || std::abs(ft - std::round(ft)) < 0.02;
    if (grout) return glm::dvec3(0.25);
    const double tone = 0.85 + 0.3 * n.lattice(static_cast<int>(fs), static_cast<int>(ft), tiles);
    return base * tone * (0.92 + 0.16 * n.fbm(s, t, 16, 4));
  });
}

Texture carpet_texture(Rng& rng, int size) {
  const glm::dvec3 base = random_tint(rng, {0.25, 0.22, 0.2}, 0.3);
  const Noise n{rng.next()};
  return make_texture(size, [&](double s, double t) { return base * (0.6 + 0.8 * n.fbm(s, t, 128, 2)) * (0.9 + 0.2 * n.fbm(s, t, 4, 3)); });
}

// --- geometry -----------------------------------------------------------------------------------

// Appends the quad a, b, c, d (counter-clockwise seen from where `normal` points) with texture
// coordinates = world position / repeat along the two in-plane axes.
void add_quad(Mesh& m, glm::dvec3 a, glm::dvec3 b, glm::dvec3 c, glm::dvec3 d, double repeat) {
  const glm::dvec3 n = glm::normalize(glm::cross(b - a, d - a));
  const glm::dvec3 e1 = glm::normalize(b - a), e2 = glm::cross(n, e1);
  const uint32_t base = static_cast<uint32_t>(m.positions.size());
  for (const glm::dvec3& p : {a, b, c, d}) {
    m.positions.emplace_back(p);
    m.normals.emplace_back(n);
    m.uvs.emplace_back(static_cast<float>(glm::dot(p, e1) / repeat), static_cast<float>(glm::dot(p, e2) / repeat));
  }
  for (uint32_t i : {0u, 1u, 2u, 0u, 2u, 3u}) m.indices.push_back(base + i);
}

// An axis-aligned box, faces pointing outwards.
void add_box(Mesh& m, glm::dvec3 lo, glm::dvec3 hi, double repeat) {
  const auto P = [&](int x, int y, int z) { return glm::dvec3(x ? hi.x : lo.x, y ? hi.y : lo.y, z ? hi.z : lo.z); };
  add_quad(m, P(0, 0, 1), P(1, 0, 1), P(1, 1, 1), P(0, 1, 1), repeat);  // top
  add_quad(m, P(0, 1, 0), P(1, 1, 0), P(1, 0, 0), P(0, 0, 0), repeat);  // bottom
  add_quad(m, P(0, 0, 0), P(1, 0, 0), P(1, 0, 1), P(0, 0, 1), repeat);  // -y
  add_quad(m, P(1, 1, 0), P(0, 1, 0), P(0, 1, 1), P(1, 1, 1), repeat);  // +y
  add_quad(m, P(0, 1, 0), P(0, 0, 0), P(0, 0, 1), P(0, 1, 1), repeat);  // -x
  add_quad(m, P(1, 0, 0), P(1, 1, 0), P(1, 1, 1), P(1, 0, 1), repeat);  // +x
}

}  // namespace

Intrinsics kinect_intrinsics(int width, int height) {
  const double sx = width / 640.0, sy = height / 480.0;
  Intrinsics K;
  K.cam = PinholeCamera{572.4114 * sx, 573.57043 * sy, (325.2611 + 0.5) * sx - 0.5, (242.04899 + 0.5) * sy - 0.5};
  K.width = width;
  K.height = height;
  return K;
}

Room make_room(Rng& rng, glm::dvec2 centre, double objects_radius, int texture_size) {
  Room room;
  // Table top: covers the objects with a margin, its centre off the objects' by what is left over.
  const double hx = std::max(objects_radius + 0.15, rng.uniform(0.45, 0.9));
  const double hy = std::max(objects_radius + 0.15, rng.uniform(0.35, 0.6));
  const glm::dvec2 slack(hx - objects_radius - 0.1, hy - objects_radius - 0.1);
  const glm::dvec2 tc = centre + glm::dvec2(rng.uniform(-slack.x, slack.x), rng.uniform(-slack.y, slack.y));
  room.table_min = tc - glm::dvec2(hx, hy);
  room.table_max = tc + glm::dvec2(hx, hy);
  const double thickness = rng.uniform(0.02, 0.04), leg = 0.05, floor_z = -rng.uniform(0.72, 0.78);

  Mesh table;
  table.name = "table";
  const int kind = rng.uniform_int(0, 3);
  if (kind <= 1) {
    table.base_color_texture = wood_texture(rng, texture_size);
  } else {
    static const glm::dvec3 plains[] = {{0.75, 0.74, 0.70}, {0.35, 0.35, 0.36}};
    table.base_color_texture = plain_texture(rng, texture_size / 4, random_tint(rng, plains[kind - 2], 0.05), 0.06);
  }
  const double repeat = kind <= 1 ? std::max(2 * hx, 2 * hy) : 0.5;
  add_box(table, {room.table_min.x, room.table_min.y, -thickness}, {room.table_max.x, room.table_max.y, 0.0}, repeat);
  for (int i = 0; i < 4; ++i) {
    const double x = (i & 1) ? room.table_max.x - 0.05 - leg : room.table_min.x + 0.05;
    const double y = (i & 2) ? room.table_max.y - 0.05 - leg : room.table_min.y + 0.05;
    add_box(table, {x, y, floor_z}, {x + leg, y + leg, -thickness}, repeat);
  }

  // Room: walls 1.8-3.2 m from the table's centre on every side, a floor and a ceiling.
  const double x0 = tc.x - rng.uniform(1.8, 3.2), x1 = tc.x + rng.uniform(1.8, 3.2);
  const double y0 = tc.y - rng.uniform(1.8, 3.2), y1 = tc.y + rng.uniform(1.8, 3.2);
  const double top = floor_z + rng.uniform(2.4, 2.8);
  Mesh floor;
  floor.name = "floor";
  floor.base_color_texture = rng.uniform() < 0.5 ? tiles_texture(rng, 512) : carpet_texture(rng, 512);
  add_quad(floor, {x0, y0, floor_z}, {x1, y0, floor_z}, {x1, y1, floor_z}, {x0, y1, floor_z}, 2.0);
  Mesh walls;
  walls.name = "walls";
  static const glm::dvec3 paints[] = {{0.80, 0.78, 0.72}, {0.70, 0.72, 0.75}, {0.78, 0.70, 0.58}, {0.60, 0.66, 0.60}};
  walls.base_color_texture = plain_texture(rng, 256, random_tint(rng, paints[rng.uniform_int(0, 3)], 0.05), 0.08);
  const auto wall = [&](glm::dvec2 a, glm::dvec2 b) {  // facing into the room
    add_quad(walls, {a.x, a.y, floor_z}, {b.x, b.y, floor_z}, {b.x, b.y, top}, {a.x, a.y, top}, 1.5);
  };
  wall({x0, y0}, {x1, y0});
  wall({x1, y0}, {x1, y1});
  wall({x1, y1}, {x0, y1});
  wall({x0, y1}, {x0, y0});
  add_quad(walls, {x0, y0, top}, {x0, y1, top}, {x1, y1, top}, {x1, y0, top}, 1.5);
  room.meshes = {std::move(table), std::move(floor), std::move(walls)};
  return room;
}

glm::dmat4 look_at(glm::dvec3 eye, glm::dvec3 target, double roll) {
  const glm::dvec3 z = glm::normalize(target - eye);
  glm::dvec3 x = glm::cross(z, glm::dvec3(0, 0, 1));
  x = glm::length(x) < 1e-9 ? glm::dvec3(1, 0, 0) : glm::normalize(x);
  glm::dvec3 y = glm::cross(z, x);  // image down
  const double c = std::cos(roll), s = std::sin(roll);
  const glm::dvec3 xr = c * x + s * y, yr = -s * x + c * y;
  // Rows of R_cam_world are the camera axes in the world frame.
  glm::dmat4 T(1.0);
  for (int k = 0; k < 3; ++k) {
    T[k][0] = xr[k];
    T[k][1] = yr[k];
    T[k][2] = z[k];
  }
  T[3] = glm::dvec4(-glm::dot(xr, eye), -glm::dot(yr, eye), -glm::dot(z, eye), 1.0);
  return T;
}

glm::dmat4 sample_camera(Rng& rng, glm::dvec3 target, const CameraOptions& o) {
  target.x += o.target_jitter * rng.gaussian();
  target.y += o.target_jitter * rng.gaussian();
  const double d = rng.uniform(o.min_distance, o.max_distance);
  const double el = rng.uniform(o.min_elevation_deg, o.max_elevation_deg) * kPi / 180;
  const double az = rng.uniform(0, 2 * kPi);
  const double roll = rng.uniform(-o.max_roll_deg, o.max_roll_deg) * kPi / 180;
  const glm::dvec3 eye = target + d * glm::dvec3(std::cos(el) * std::cos(az), std::cos(el) * std::sin(az), std::sin(el));
  return look_at(eye, target, roll);
}

WorldLighting sample_lighting(Rng& rng) {
  WorldLighting w;
  const double amb = rng.uniform(0.15, 0.35);
  w.ambient = glm::vec3(random_tint(rng, glm::dvec3(amb), 0.05));
  const int n = rng.uniform_int(1, 2);
  for (int i = 0; i < n; ++i) {
    const double el = rng.uniform(35, 85) * kPi / 180, az = rng.uniform(0, 2 * kPi);
    // Warm (tungsten) to cool (daylight) white.
    const double warmth = rng.uniform(-1, 1);
    const glm::dvec3 tint(1.0 + 0.12 * warmth, 1.0, 1.0 - 0.18 * warmth);
    const double strength = rng.uniform(0.5, 0.95) / n;
    Light l;
    l.type = Light::Type::directional;
    l.vector = glm::vec3(-std::cos(el) * std::cos(az), -std::cos(el) * std::sin(az), -std::sin(el));
    l.color = glm::vec3(tint * strength);
    w.lights.push_back(l);
  }
  return w;
}

Lighting to_camera(const WorldLighting& world, const glm::dmat4& T_cam_world) {
  Lighting l;
  l.ambient = world.ambient;
  for (Light light : world.lights) {
    light.vector = light.type == Light::Type::directional
                       ? glm::vec3(glm::dmat3(T_cam_world) * glm::dvec3(light.vector))
                       : glm::vec3(T_cam_world * glm::dvec4(glm::dvec3(light.vector), 1.0));
    l.lights.push_back(light);
  }
  return l;
}

}  // namespace sand::synth
