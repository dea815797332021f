#include "sand/detector/train_data.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>
#include <memory>
#include <optional>
#include <random>
#include <regex>
#include <set>

#include <glm/gtc/matrix_transform.hpp>
#include <glm/gtc/quaternion.hpp>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "sand/detector/geometry.hpp"
#include "sand/engine/color_renderer.hpp"
#include "sand/engine/error.hpp"
#include "sand/io/bop.hpp"

namespace sand::detector {

namespace fs = std::filesystem;

namespace {

// Portable draws: std::mt19937_64's sequence is fixed by the standard, the distributions of
// <random> are not, so uniform and Gaussian draws are our own.
class Rng {
 public:
  explicit Rng(uint64_t seed) : e_(seed) {}
  double uniform() { return static_cast<double>(e_() >> 11) * 0x1.0p-53; }
  double uniform(double a, double b) { return a + (b - a) * uniform(); }
  int uniform_int(int lo, int hi) { return lo + static_cast<int>(uniform() * (hi - lo + 1) * (1 - 1e-12)); }
  bool chance(double p) { return uniform() < p; }
  double gaussian() {
    const double u1 = 1.0 - uniform(), u2 = uniform();
    return std::sqrt(-2.0 * std::log(u1)) * std::cos(6.283185307179586 * u2);
  }
  uint64_t next() { return e_(); }

 private:
  std::mt19937_64 e_;
};

uint64_t mix64(uint64_t x) {
  x += 0x9e3779b97f4a7c15ull;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ull;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebull;
  return x ^ (x >> 31);
}

glm::mat3 random_rotation(Rng& rng) {
  glm::quat q(static_cast<float>(rng.gaussian()), static_cast<float>(rng.gaussian()),
              static_cast<float>(rng.gaussian()), static_cast<float>(rng.gaussian()));
  return glm::mat3_cast(glm::normalize(q));
}

struct Model {
  Mesh mesh;
  BoundingSphere sphere;
};

// Pose of a model rotated by R about its bounding-sphere centre, that centre at p (camera frame).
glm::mat4 pose(const Model& m, const glm::mat3& R, glm::dvec3 p) {
  glm::mat4 T(R);
  T[3] = glm::vec4(glm::vec3(p) - R * m.sphere.centre, 1.0f);
  return T;
}

// Projected box of every vertex on the normalised image plane (x / z, y / z).
glm::dvec4 normalised_box(const Model& m, const glm::mat4& T) {
  glm::dvec4 b(1e30, 1e30, -1e30, -1e30);
  for (const glm::vec3& v : m.mesh.positions) {
    const glm::vec4 p = T * glm::vec4(v, 1.0f);
    const double x = p.x / p.z, y = p.y / p.z;
    b = {std::min(b.x, x), std::min(b.y, y), std::max(b.z, x), std::max(b.w, y)};
  }
  return b;
}

// --- backgrounds ------------------------------------------------------------------------------

cv::Vec3f random_colour(Rng& rng) {
  return {static_cast<float>(rng.uniform(0, 255)), static_cast<float>(rng.uniform(0, 255)),
          static_cast<float>(rng.uniform(0, 255))};
}

cv::Mat value_noise(int S, Rng& rng, cv::RNG& cvrng) {
  cv::Mat acc(S, S, CV_32F, cv::Scalar(0));
  double amp = 1.0, total = 0;
  int g = rng.uniform_int(2, 6);
  for (int octave = 0; octave < 4 && g <= S; ++octave, g *= 2, amp *= rng.uniform(0.35, 0.65)) {
    cv::Mat grid(g, g, CV_32F);
    cvrng.fill(grid, cv::RNG::UNIFORM, 0.0, 1.0);
    cv::Mat up;
    cv::resize(grid, up, cv::Size(S, S), 0, 0, cv::INTER_CUBIC);
    acc += amp * up;
    total += amp;
  }
  return acc / total;
}

// A S x S BGR float image (0..255) of one of five kinds of procedural texture.
cv::Mat background(int S, Rng& rng, cv::RNG& cvrng) {
  const cv::Vec3f a = random_colour(rng), b = random_colour(rng);
  cv::Mat t(S, S, CV_32F);
  switch (rng.uniform_int(0, 4)) {
    case 0:  // value noise (stone, cloth, foliage)
      t = value_noise(S, rng, cvrng);
      break;
    case 1: {  // stripes, warped by noise (wood grain)
      const double k = rng.uniform(0.02, 0.4), th = rng.uniform(0, 3.14159), warp = rng.uniform(0, 6);
      const cv::Mat n = value_noise(S, rng, cvrng);
      for (int y = 0; y < S; ++y)
        for (int x = 0; x < S; ++x)
          t.at<float>(y, x) = static_cast<float>(0.5 + 0.5 * std::sin(k * (x * std::cos(th) + y * std::sin(th)) + warp * n.at<float>(y, x)));
      break;
    }
    case 2: {  // tiles
      const double size = rng.uniform(8, 80), th = rng.uniform(0, 3.14159);
      for (int y = 0; y < S; ++y)
        for (int x = 0; x < S; ++x) {
          const double u = x * std::cos(th) + y * std::sin(th), v = -x * std::sin(th) + y * std::cos(th);
          t.at<float>(y, x) = ((static_cast<int>(std::floor(u / size)) + static_cast<int>(std::floor(v / size))) & 1) ? 1.0f : 0.0f;
        }
      break;
    }
    case 3: {  // linear gradient
      const double th = rng.uniform(0, 6.2832);
      for (int y = 0; y < S; ++y)
        for (int x = 0; x < S; ++x)
          t.at<float>(y, x) = static_cast<float>(std::clamp(0.5 + ((x - S / 2.0) * std::cos(th) + (y - S / 2.0) * std::sin(th)) / S, 0.0, 1.0));
      break;
    }
    default:  // flat
      t.setTo(0.0f);
  }
  cv::Mat out(S, S, CV_32FC3);
  for (int y = 0; y < S; ++y)
    for (int x = 0; x < S; ++x) {
      const float w = t.at<float>(y, x);
      out.at<cv::Vec3f>(y, x) = a * (1 - w) + b * w;
    }
  cv::Mat grain(S, S, CV_32FC3);
  cvrng.fill(grain, cv::RNG::NORMAL, 0.0, rng.uniform(0, 20));
  return out + grain;
}

Lighting random_lighting(Rng& rng) {
  Lighting l;
  const auto tint = [&] {
    return glm::vec3(static_cast<float>(rng.uniform(0.85, 1.15)), static_cast<float>(rng.uniform(0.85, 1.15)),
                     static_cast<float>(rng.uniform(0.85, 1.15)));
  };
  l.ambient = static_cast<float>(rng.uniform(0.1, 0.45)) * tint();
  const int n = rng.uniform_int(1, 2);
  for (int i = 0; i < n; ++i) {
    Light light;
    // Direction of travel: away from the camera side, so surfaces facing the camera are lit.
    light.vector = glm::normalize(glm::vec3(static_cast<float>(rng.uniform(-1, 1)), static_cast<float>(rng.uniform(-1, 1)),
                                            static_cast<float>(rng.uniform(0.3, 1.5))));
    light.color = static_cast<float>(rng.uniform(0.3, 1.0)) * tint();
    l.lights.push_back(light);
  }
  return l;
}

// What a camera does to every crop (float BGR 0..255 in, 8-bit out), in the order a camera does
// it: exposure, white balance, optics (defocus, motion or a slight Gaussian blur), the response
// curve (gamma and contrast), signal-dependent sensor noise, 8-bit quantisation, JPEG.
void photometric(Rng& rng, cv::RNG& cvrng, cv::Mat f, cv::Mat& bgr) {
  f = f * std::exp(rng.uniform(std::log(0.6), std::log(1.5)));
  const cv::Scalar wb(rng.uniform(0.8, 1.2), rng.uniform(0.92, 1.08), rng.uniform(0.8, 1.2));
  cv::multiply(f, wb, f);
  const double optics = rng.uniform();
  if (optics < 0.2) {  // defocus: a disc of radius r
    const double r = rng.uniform(1.0, 2.5);
    const int k = 2 * static_cast<int>(std::ceil(r)) + 1;
    cv::Mat disc(k, k, CV_32F, cv::Scalar(0));
    cv::circle(disc, {k / 2, k / 2}, static_cast<int>(std::lround(r)), cv::Scalar(1), cv::FILLED, cv::LINE_AA);
    cv::filter2D(f, f, -1, disc / cv::sum(disc)[0], {-1, -1}, 0, cv::BORDER_REFLECT_101);
  } else if (optics < 0.4) {  // motion: a line of length L at a random angle
    const double L = rng.uniform(3, 9), th = rng.uniform(0, 3.14159);
    const int k = 2 * static_cast<int>(std::ceil(L / 2)) + 1;
    cv::Mat line(k, k, CV_32F, cv::Scalar(0));
    const cv::Point2d d(0.5 * L * std::cos(th), 0.5 * L * std::sin(th)), c(k / 2, k / 2);
    cv::line(line, c - d, c + d, cv::Scalar(1), 1, cv::LINE_AA);
    cv::filter2D(f, f, -1, line / cv::sum(line)[0], {-1, -1}, 0, cv::BORDER_REFLECT_101);
  } else if (optics < 0.8) {
    cv::GaussianBlur(f, f, cv::Size(0, 0), rng.uniform(0.3, 1.2));
  }
  // Response curve on the normalised signal: gamma, then contrast about mid-grey, then an offset.
  const double gamma = rng.uniform(0.75, 1.35), contrast = rng.uniform(0.8, 1.25), offset = rng.uniform(-15, 15);
  cv::Mat x;
  cv::max(f * (1.0 / 255.0), 0.0, x);
  cv::min(x, 1.0, x);
  cv::pow(x, gamma, x);
  f = (x - cv::Scalar::all(0.5)) * (255.0 * contrast) + cv::Scalar::all(127.5 + offset);
  // Shot noise (variance proportional to the signal) and read noise.
  const double shot = rng.uniform(0.0, 0.6), read = rng.uniform(1.0, 6.0);
  cv::Mat var;
  cv::max(f, 0.0, var);
  var = var * shot + cv::Scalar::all(read * read);
  cv::sqrt(var, var);
  cv::Mat noise(f.rows, f.cols, CV_32FC3);
  cvrng.fill(noise, cv::RNG::NORMAL, 0.0, 1.0);
  f += noise.mul(var);
  f.convertTo(bgr, CV_8UC3);  // saturating
  if (rng.chance(0.5)) {
    std::vector<uchar> jpg;
    cv::imencode(".jpg", bgr, jpg, {cv::IMWRITE_JPEG_QUALITY, rng.uniform_int(30, 95)});
    bgr = cv::imdecode(jpg, cv::IMREAD_COLOR);
  }
}

// --- crops of synthetic scenes --------------------------------------------------------------------

struct SceneInstance {
  int scene = 0, im_id = 0;
  glm::dvec4 box;  // bbox_visib x, y, w, h
};

class SceneSource {
 public:
  SceneSource(const fs::path& root) : ds_(root) {
    for (int scene : ds_.scenes()) {
      const auto info = ds_.scene_gt_info(scene);
      if (!info) throw Error((ds_.scene_dir(scene) / "scene_gt_info.json").string() + ": missing (needed for the scene crops, TrainDataOptions::scenes)");
      const auto gt = ds_.scene_gt(scene);
      for (const auto& [im, list] : gt) {
        frames_.push_back({scene, im});
        const auto it = info->find(im);
        if (it == info->end()) continue;
        for (size_t k = 0; k < list.size() && k < it->second.size(); ++k) {
          const GtInfo& g = it->second[k];
          if (!g.bbox_visib_valid()) continue;
          all_[{scene, im}].push_back(g.bbox_visib);
          if (std::max(g.bbox_visib[2], g.bbox_visib[3]) >= 16) by_obj_[list[k].obj_id].push_back({scene, im, g.bbox_visib});
        }
      }
    }
    if (frames_.empty()) throw Error(root.string() + ": no frames with ground truth (is it a `sand make-scenes` dataset?)");
  }
  const std::vector<SceneInstance>* instances(int obj_id) const {
    const auto it = by_obj_.find(obj_id);
    return it == by_obj_.end() || it->second.empty() ? nullptr : &it->second;
  }
  const std::vector<std::pair<int, int>>& frames() const { return frames_; }
  const std::vector<glm::dvec4>& boxes(int scene, int im) const {
    static const std::vector<glm::dvec4> none;
    const auto it = all_.find({scene, im});
    return it == all_.end() ? none : it->second;
  }
  cv::Mat rgb(int scene, int im) const {
    const fs::path f = ds_.scene_dir(scene) / "rgb" / (bop_id6(im) + ".png");
    cv::Mat m = cv::imread(f.string(), cv::IMREAD_COLOR);
    if (m.empty()) throw Error(f.string() + ": cannot read the scene image");
    return m;
  }

 private:
  BopDataset ds_;
  std::vector<std::pair<int, int>> frames_;
  std::map<std::pair<int, int>, std::vector<glm::dvec4>> all_;
  std::map<int, std::vector<SceneInstance>> by_obj_;
};

// The square [x0, x0 + side) x [y0, y0 + side) of `img` resized to S x S (reflected outside).
cv::Mat crop_square(const cv::Mat& img, double x0, double y0, double side, int S) {
  const double k = S / side;
  const cv::Mat A = (cv::Mat_<double>(2, 3) << k, 0, -k * x0 + 0.5 * k - 0.5, 0, k, -k * y0 + 0.5 * k - 0.5);
  // warpAffine has no area filter: when shrinking, blur first so that the crop does not alias.
  cv::Mat src = img;
  if (k < 1) cv::GaussianBlur(img, src, cv::Size(0, 0), 0.5 / k);
  cv::Mat out;
  cv::warpAffine(src, out, A, cv::Size(S, S), cv::INTER_LINEAR, cv::BORDER_REFLECT_101);
  cv::Mat f;
  out.convertTo(f, CV_32FC3);
  return f;
}

// --- photographs -------------------------------------------------------------------------------

// A GIMP pattern (.pat, as gimp-data ships them): a big-endian header of 32-bit words (header
// size, version 1, width, height, bytes per pixel 1-4, "GPAT") and a name, then the pixels,
// row-major, grey / grey+alpha / RGB / RGBA.
cv::Mat read_gimp_pattern(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  const std::string b((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const auto word = [&](size_t k) {
    const auto* u = reinterpret_cast<const unsigned char*>(b.data()) + 4 * k;
    return (uint32_t{u[0]} << 24) | (uint32_t{u[1]} << 16) | (uint32_t{u[2]} << 8) | uint32_t{u[3]};
  };
  if (b.size() < 24 || b.compare(20, 4, "GPAT") != 0) throw Error(path.string() + ": not a GIMP pattern (no GPAT header)");
  const uint32_t header = word(0), w = word(2), h = word(3), bpp = word(4);
  if (bpp < 1 || bpp > 4 || w == 0 || h == 0 || w > 16384 || h > 16384 || b.size() < header + size_t{w} * h * bpp)
    throw Error(path.string() + ": truncated or malformed GIMP pattern");
  cv::Mat px(static_cast<int>(h), static_cast<int>(w), CV_8UC(static_cast<int>(bpp)), const_cast<char*>(b.data() + header));
  cv::Mat bgr;
  static const int code[] = {cv::COLOR_GRAY2BGR, cv::COLOR_GRAY2BGR, cv::COLOR_RGB2BGR, cv::COLOR_RGBA2BGR};
  if (bpp == 2) {
    std::vector<cv::Mat> ch;
    cv::split(px, ch);
    cv::cvtColor(ch[0], bgr, cv::COLOR_GRAY2BGR);
  } else {
    cv::cvtColor(px, bgr, code[bpp - 1]);
  }
  return bgr.clone();
}

// A file name's extension in lower case (".jpg" for "a.JPG").
std::string lower_extension(const fs::path& p) {
  std::string ext = p.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return ext;
}

// A photograph as 8-bit BGR, its long side at most 1024 px (area-filtered).
cv::Mat read_photo(const fs::path& path) {
  cv::Mat m = lower_extension(path) == ".pat" ? read_gimp_pattern(path) : cv::imread(path.string(), cv::IMREAD_COLOR);
  if (m.empty()) throw Error(path.string() + ": cannot read the photograph");
  const int L = std::max(m.cols, m.rows);
  if (L > 1024) cv::resize(m, m, cv::Size(), 1024.0 / L, 1024.0 / L, cv::INTER_AREA);
  return m;
}

// A S x S float BGR crop of a photograph: a random square of side 15-100 % of its short side
// (log-uniform), or for a small photo (a texture, short side < 2 S) the photo tiled at a scale of
// 0.5-2; then a random mirror and quarter turn, colour gains of 0.85-1.15 per channel and a
// saturation scale of 0.5-1.3.
cv::Mat photo_crop(const cv::Mat& photo, int S, Rng& rng) {
  const int short_side = std::min(photo.cols, photo.rows);
  cv::Mat src = photo;
  double side = 0;
  if (short_side >= 2 * S) {
    side = short_side * std::exp(rng.uniform(std::log(0.15), 0.0));
  } else {
    side = S / rng.uniform(0.5, 2.0);
    const int n = static_cast<int>(std::ceil(side / short_side)) + 1;
    cv::repeat(photo, n, n, src);
  }
  const double x0 = rng.uniform(0, std::max(0.0, src.cols - side)), y0 = rng.uniform(0, std::max(0.0, src.rows - side));
  cv::Mat f = crop_square(src, x0, y0, side, S);
  if (rng.chance(0.5)) cv::flip(f, f, 1);
  const int turn = rng.uniform_int(0, 3);
  if (turn > 0) cv::rotate(f, f, turn - 1);  // ROTATE_90_CLOCKWISE, ROTATE_180, ROTATE_90_COUNTERCLOCKWISE
  std::vector<cv::Mat> ch;
  cv::split(f, ch);
  const cv::Mat grey = (ch[0] + ch[1] + ch[2]) / 3.0;
  const double sat = rng.uniform(0.5, 1.3);
  for (cv::Mat& c : ch) c = (grey + sat * (c - grey)) * rng.uniform(0.85, 1.15);
  cv::merge(ch, f);
  return f;
}

// --- one image --------------------------------------------------------------------------------

struct Placed {
  uint32_t model = 0;
  glm::mat4 T{1.0f};
  bool front = false;
};

struct Patch {
  cv::Mat mask;     // 8-bit, 255 inside
  cv::Mat texture;  // float BGR
};

struct Label {
  bool scene = false;  // cropped from a scene (else rendered)
  int scene_id = -1;   // that scene's id (-1 for a rendered crop)
  int cls = 0, obj_id = 0, bin = -1;
  int xmin = -1, ymin = -1, xmax = -1, ymax = -1;
  double visib = 0, fill = 0;
};

class Generator {
 public:
  Generator(const TrainDataOptions& o, std::vector<Model> models, std::vector<cv::Mat> photos)
      : o_(o), models_(std::move(models)), photos_(std::move(photos)) {
    for (const Model& m : models_) meshes_.push_back(m.mesh);
  }

  // Renders image `i` of class `cls` (0 = background) into `bgr`; returns its label.
  Label make(int i, int cls, cv::Mat& bgr);

 private:
  const TrainDataOptions& o_;
  std::vector<Model> models_;
  std::vector<Mesh> meshes_;  // colour factors jittered per image
  std::vector<cv::Mat> photos_;

  ColorImage render(const Intrinsics& K, const std::vector<Placed>& objs, const Lighting& light) {
    std::vector<SceneObject> so;
    for (const Placed& p : objs) so.push_back({p.model, p.T});
    return cpu_render_color(meshes_, K, so, light);
  }
  void clutter(Rng& rng, const Intrinsics& K, double z0, double r0, glm::dvec2 centre_px, double long_px,
               int exclude, std::vector<Placed>& objs);
  double near_misses(Rng& rng, Intrinsics& K, std::vector<Placed>& objs);
  cv::Mat backdrop(Rng& rng, cv::RNG& cvrng);
  Patch patch(Rng& rng, cv::RNG& cvrng, glm::dvec4 box);
  void finish(Rng& rng, cv::RNG& cvrng, const ColorImage& img, const Intrinsics& K, const Lighting& light,
              const Patch* occluder, cv::Mat& bgr);
  bool from_scene(Rng& rng, cv::RNG& cvrng, int cls, cv::Mat& bgr, Label& lab);

 public:
  std::unique_ptr<SceneSource> scenes;
};

void Generator::clutter(Rng& rng, const Intrinsics& K, double z0, double r0, glm::dvec2 centre_px, double long_px,
                        int exclude, std::vector<Placed>& objs) {
  const int n = rng.uniform_int(0, o_.clutter_max);
  const double S = o_.size;
  for (int k = 0; k < n; ++k) {
    int m = rng.uniform_int(0, static_cast<int>(models_.size()) - 1);
    if (models_.size() > 1 && m == exclude) m = (m + 1) % static_cast<int>(models_.size());
    const Model& mod = models_[static_cast<size_t>(m)];
    const double rc = mod.sphere.radius;
    const bool front = rng.chance(0.35) && z0 - r0 - rc > 0.2 + rc;
    double z = 0;
    glm::dvec2 px;
    if (front) {
      z = rng.uniform(std::max(0.2 + rc, z0 - r0 - rc - 0.3), z0 - r0 - rc);
      const double th = rng.uniform(0, 6.2832), rc_px = K.cam.fx * rc / z;
      px = centre_px + rng.uniform(0.7, 1.2) * (0.5 * long_px + rc_px) * glm::dvec2(std::cos(th), std::sin(th));
    } else {
      z = z0 + r0 + rc + rng.uniform(0.0, 1.2);
      px = {rng.uniform(-0.1 * S, 1.1 * S), rng.uniform(-0.1 * S, 1.1 * S)};
    }
    const glm::dvec3 p((px.x - K.cam.cx) * z / K.cam.fx, (px.y - K.cam.cy) * z / K.cam.fy, z);
    objs.push_back({static_cast<uint32_t>(m), pose(mod, random_rotation(rng), p), front});
  }
}

// Objects a window must not fire on (kNearMiss* in the header): small, far off the crop centre, or
// so large that the window sees only a part of it. Returns the largest long side / S placed (the
// background's `fill`; 0 when none). May raise K's focal length before the first object is placed,
// so that a part stays beyond the near plane.
double Generator::near_misses(Rng& rng, Intrinsics& K, std::vector<Placed>& objs) {
  const int n = rng.uniform_int(1, 3);
  const double S = o_.size;
  std::vector<double> kinds(static_cast<size_t>(n));
  for (double& k : kinds) k = rng.uniform(0, 1);
  std::sort(kinds.begin(), kinds.end());  // parts first: the first may set the focal length
  double largest = 0;
  for (const double kind : kinds) {
    const int m = rng.uniform_int(0, static_cast<int>(models_.size()) - 1);
    const Model& mod = models_[static_cast<size_t>(m)];
    const double r = mod.sphere.radius;
    const bool part = kind < kNearMissPartShare, small = !part && kind < kNearMissPartShare + 0.5 * (1 - kNearMissPartShare);
    const double long_px = (small  ? rng.uniform(kNearMissSmall[0], kNearMissSmall[1])
                            : part ? rng.uniform(kNearMissPart[0], kNearMissPart[1])
                                   : rng.uniform(kNearMissOff[0], kNearMissOff[1])) * S;
    // Approximate the projected long side by the sphere's diameter.
    double z = K.cam.fx * 2.0 * r / long_px;
    const double z_min = r + 0.1;  // the whole sphere 5 cm beyond the colour renderer's near plane
    if (z < z_min) {
      if (!objs.empty()) continue;  // the focal length is fixed by the objects already placed
      K.cam.fx = K.cam.fy = long_px * z_min / (2.0 * r);
      z = z_min;
    }
    glm::dvec2 px{rng.uniform(0, S), rng.uniform(0, S)};
    if (!small && !part) {
      const double th = rng.uniform(0, 6.2832), d = rng.uniform(kNearMissOffCentre[0], kNearMissOffCentre[1]) * S;
      px = glm::dvec2(S / 2, S / 2) + d * glm::dvec2(std::cos(th), std::sin(th)) / std::max(std::abs(std::cos(th)), std::abs(std::sin(th)));
    }
    const glm::dvec3 p((px.x - K.cam.cx) * z / K.cam.fx, (px.y - K.cam.cy) * z / K.cam.fy, z);
    objs.push_back({static_cast<uint32_t>(m), pose(mod, random_rotation(rng), p), false});
    largest = std::max(largest, long_px / S);
  }
  return largest;
}

cv::Mat Generator::backdrop(Rng& rng, cv::RNG& cvrng) {
  if (!photos_.empty() && rng.chance(o_.photo_fraction))
    return photo_crop(photos_[static_cast<size_t>(rng.uniform_int(0, static_cast<int>(photos_.size()) - 1))], o_.size, rng);
  return background(o_.size, rng, cvrng);
}

// An occluding patch: an ellipse of texture (a photograph when there are any) centred near the
// boundary of the main object's box, radii 10-40 % of S, at a random angle.
Patch Generator::patch(Rng& rng, cv::RNG& cvrng, glm::dvec4 box) {
  const int S = o_.size;
  Patch p;
  p.mask = cv::Mat(S, S, CV_8U, cv::Scalar(0));
  const double th = rng.uniform(0, 6.2832);
  const glm::dvec2 c(0.5 * (box.x + box.z), 0.5 * (box.y + box.w)), half(0.5 * (box.z - box.x), 0.5 * (box.w - box.y));
  const glm::dvec2 at = c + rng.uniform(0.7, 1.3) * half * glm::dvec2(std::cos(th), std::sin(th));
  const cv::Size axes(static_cast<int>(rng.uniform(0.1, 0.4) * S), static_cast<int>(rng.uniform(0.1, 0.4) * S));
  cv::ellipse(p.mask, cv::Point(static_cast<int>(at.x), static_cast<int>(at.y)), axes, rng.uniform(0, 180), 0, 360, cv::Scalar(255), cv::FILLED);
  p.texture = backdrop(rng, cvrng);
  return p;
}

void Generator::finish(Rng& rng, cv::RNG& cvrng, const ColorImage& img, const Intrinsics& K, const Lighting& light,
                       const Patch* occluder, cv::Mat& bgr) {
  const int S = o_.size;
  cv::Mat bg = backdrop(rng, cvrng);
  cv::Mat obj(S, S, CV_32F, cv::Scalar(0));
  for (int y = 0; y < S; ++y)
    for (int x = 0; x < S; ++x) obj.at<float>(y, x) = img.label[static_cast<size_t>(y) * S + x] ? 1.0f : 0.0f;
  // A cast shadow on the support: the objects' silhouette, offset away from the light and
  // blurred, darkening the background by 20-65 %.
  if (cv::countNonZero(obj) > 0 && rng.chance(0.6)) {
    const double th = rng.uniform(0, 6.2832), d = rng.uniform(0.02, 0.12) * S;
    const cv::Mat A = (cv::Mat_<double>(2, 3) << 1, 0, d * std::cos(th), 0, 1, d * std::sin(th));
    cv::Mat sh;
    cv::warpAffine(obj, sh, A, obj.size(), cv::INTER_LINEAR, cv::BORDER_CONSTANT, cv::Scalar(0));
    cv::GaussianBlur(sh, sh, cv::Size(0, 0), rng.uniform(1.5, 6.0));
    const double a = rng.uniform(0.2, 0.65);
    cv::Mat keep = 1.0 - a * sh, keep3;
    cv::merge(std::vector<cv::Mat>{keep, keep, keep}, keep3);
    bg = bg.mul(keep3);
  }
  // Specular highlights (the renderer is Lambertian): Blinn-Phong on normals from the rendered
  // depth, strength 0.1-0.8 of full scale, shininess 8-64, for half of the images.
  const bool specular = rng.chance(0.5);
  const double ks = rng.uniform(0.1, 0.8) * 255.0, shininess = rng.uniform(8, 64);
  const auto point = [&](int x, int y) {
    const double z = img.depth[static_cast<size_t>(y) * S + x];
    return glm::dvec3((x - K.cam.cx) * z / K.cam.fx, (y - K.cam.cy) * z / K.cam.fy, z);
  };
  cv::Mat f(S, S, CV_32FC3);
  for (int y = 0; y < S; ++y)
    for (int x = 0; x < S; ++x) {
      const size_t p = static_cast<size_t>(y) * S + x;
      const uint16_t l = img.label[p];
      if (!l) {
        f.at<cv::Vec3f>(y, x) = bg.at<cv::Vec3f>(y, x);
        continue;
      }
      cv::Vec3f c(img.rgb[3 * p + 2], img.rgb[3 * p + 1], img.rgb[3 * p]);
      if (specular && x > 0 && y > 0 && x + 1 < S && y + 1 < S && img.label[p - 1] == l && img.label[p + 1] == l &&
          img.label[p - S] == l && img.label[p + S] == l) {
        const glm::dvec3 P = point(x, y);
        glm::dvec3 n = glm::cross(point(x + 1, y) - point(x - 1, y), point(x, y + 1) - point(x, y - 1));
        if (glm::length(n) > 0) {
          n = glm::normalize(n);
          if (glm::dot(n, P) > 0) n = -n;
          const glm::dvec3 v = -glm::normalize(P);
          glm::dvec3 add(0);
          for (const Light& L : light.lights) {
            const glm::dvec3 h = glm::normalize(-glm::dvec3(L.vector) + v);
            add += ks * std::pow(std::max(0.0, glm::dot(n, h)), shininess) * glm::dvec3(L.color);
          }
          c += cv::Vec3f(static_cast<float>(add.z), static_cast<float>(add.y), static_cast<float>(add.x));
        }
      }
      f.at<cv::Vec3f>(y, x) = c;
    }
  if (occluder) occluder->texture.copyTo(f, occluder->mask);
  photometric(rng, cvrng, f, bgr);
}

bool Generator::from_scene(Rng& rng, cv::RNG& cvrng, int cls, cv::Mat& bgr, Label& lab) {
  const double S = o_.size;
  if (cls > 0) {
    const auto* list = scenes->instances(o_.objects[static_cast<size_t>(cls - 1)].obj_id);
    if (!list) return false;
    const SceneInstance& in = (*list)[static_cast<size_t>(rng.uniform_int(0, static_cast<int>(list->size()) - 1))];
    const double L = std::max(in.box[2], in.box[3]);
    const double side = L / rng.uniform(o_.fill_min, o_.fill_max);
    const double cx = in.box[0] + 0.5 * in.box[2] + rng.uniform(-1, 1) * o_.centre_jitter * side;
    const double cy = in.box[1] + 0.5 * in.box[3] + rng.uniform(-1, 1) * o_.centre_jitter * side;
    const double x0 = cx - 0.5 * side, y0 = cy - 0.5 * side, k = S / side;
    photometric(rng, cvrng, crop_square(scenes->rgb(in.scene, in.im_id), x0, y0, side, o_.size), bgr);
    lab.scene_id = in.scene;
    const auto px = [&](double v) { return std::clamp(static_cast<int>(std::lround(v)), 0, o_.size); };
    lab.xmin = px((in.box[0] - x0) * k), lab.ymin = px((in.box[1] - y0) * k);
    lab.xmax = px((in.box[0] + in.box[2] - x0) * k), lab.ymax = px((in.box[1] + in.box[3] - y0) * k);
    if (lab.xmax <= lab.xmin || lab.ymax <= lab.ymin) return false;
    lab.bin = aspect_bin(lab.xmax - lab.xmin, lab.ymax - lab.ymin, {kAspectLog2Centres.begin(), kAspectLog2Centres.end()});
    lab.visib = 1;  // of the visible box (the scene's occlusion is in the image)
    lab.fill = std::max(lab.xmax - lab.xmin, lab.ymax - lab.ymin) / S;
    return true;
  }
  for (int attempt = 0; attempt < 20; ++attempt) {
    const auto& [scene, im] = scenes->frames()[static_cast<size_t>(rng.uniform_int(0, static_cast<int>(scenes->frames().size()) - 1))];
    const cv::Mat img = scenes->rgb(scene, im);
    const auto& boxes = scenes->boxes(scene, im);
    double side = std::min({std::exp(rng.uniform(std::log(80.0), std::log(480.0))), double(img.cols), double(img.rows)});
    double x0 = rng.uniform(0, img.cols - side), y0 = rng.uniform(0, img.rows - side);
    // A part (kScenePartFraction of them): a window centred inside an instance's box whose long
    // side is kNearMissPart x the window's, the window at least kScenePartMinSide pixels.
    int part = -1;
    if (!boxes.empty() && rng.chance(kScenePartFraction)) {
      part = rng.uniform_int(0, static_cast<int>(boxes.size()) - 1);
      const glm::dvec4& b = boxes[static_cast<size_t>(part)];
      const double L = std::max(b[2], b[3]);
      if (L < kNearMissPart[0] * kScenePartMinSide) continue;
      side = L / rng.uniform(kNearMissPart[0], std::min(kNearMissPart[1], L / kScenePartMinSide));
      x0 = b[0] + rng.uniform(0, b[2]) - 0.5 * side, y0 = b[1] + rng.uniform(0, b[3]) - 0.5 * side;
      lab.fill = L / side;
    }
    // No other instance is one a window of this side and place fires on (kNearMiss* bounds).
    bool clear = true;
    for (size_t q = 0; q < boxes.size(); ++q) {
      if (static_cast<int>(q) == part) continue;
      const glm::dvec4& b = boxes[q];
      const double L = std::max(b[2], b[3]);
      const double dx = std::abs(b[0] + 0.5 * b[2] - (x0 + 0.5 * side)), dy = std::abs(b[1] + 0.5 * b[3] - (y0 + 0.5 * side));
      if (L >= kNearMissSmall[1] * side && L < kNearMissPart[0] * side && std::max(dx, dy) < kNearMissOffCentre[0] * side) clear = false;
    }
    if (!clear) continue;
    photometric(rng, cvrng, crop_square(img, x0, y0, side, o_.size), bgr);
    lab.scene_id = scene;
    return true;
  }
  return false;
}

Label Generator::make(int i, int cls, cv::Mat& bgr) {
  Rng rng(mix64(o_.seed ^ mix64(static_cast<uint64_t>(i) + 1)));
  cv::RNG cvrng(rng.next());
  const double S = o_.size;
  if (scenes && rng.chance(o_.scene_fraction)) {
    Label lab;
    lab.cls = cls;
    lab.scene = true;
    if (from_scene(rng, cvrng, cls, bgr, lab)) return lab;
    lab = Label{};  // no instance or no clear window: a rendered crop
  }
  for (size_t m = 0; m < models_.size(); ++m) {
    meshes_[m].base_color_factor = models_[m].mesh.base_color_factor;
    for (int c = 0; c < 3; ++c) meshes_[m].base_color_factor[c] *= static_cast<float>(rng.uniform(0.8, 1.2));
  }
  const Lighting light = random_lighting(rng);
  Intrinsics K;
  K.width = K.height = o_.size;
  Label lab;
  lab.cls = cls;
  std::vector<Placed> objs;
  if (cls == 0) {
    K.cam = {S * rng.uniform(1.0, 2.5), 0, S / 2 - 0.5, S / 2 - 0.5};
    K.cam.fy = K.cam.fx;
    if (rng.chance(kNearMissShare)) lab.fill = near_misses(rng, K, objs);
    const ColorImage img = render(K, objs, light);
    std::optional<Patch> p;
    if (rng.chance(o_.patch_fraction)) {
      const glm::dvec2 c(rng.uniform(0, S), rng.uniform(0, S));
      p = patch(rng, cvrng, {c.x, c.y, c.x, c.y});
    }
    finish(rng, cvrng, img, K, light, p ? &*p : nullptr, bgr);
    return lab;
  }
  const int m = cls - 1;
  const Model& main = models_[static_cast<size_t>(m)];
  const double z0 = rng.uniform(0.5, 1.5);
  const glm::mat4 T0 = pose(main, random_rotation(rng), {0, 0, z0});
  const glm::dvec4 nb = normalised_box(main, T0);
  const double fill = rng.uniform(o_.fill_min, o_.fill_max);
  const double F = fill * S / std::max(nb.z - nb.x, nb.w - nb.y);
  const glm::dvec2 centre(S / 2 + rng.uniform(-1, 1) * o_.centre_jitter * S, S / 2 + rng.uniform(-1, 1) * o_.centre_jitter * S);
  // Continuous coordinates: the box centre (box convention) c maps to u = c - 0.5.
  K.cam = {F, F, centre.x - 0.5 - F * 0.5 * (nb.x + nb.z), centre.y - 0.5 - F * 0.5 * (nb.y + nb.w)};
  objs.push_back({static_cast<uint32_t>(m), T0, false});
  clutter(rng, K, z0, main.sphere.radius, centre, fill * S, m, objs);
  ColorImage img = render(K, objs, light);
  const auto count = [](const ColorImage& im) { return static_cast<double>(std::count(im.label.begin(), im.label.end(), uint16_t{1})); };
  const bool any_front = std::any_of(objs.begin(), objs.end(), [](const Placed& p) { return p.front; });
  const double full = any_front ? count(render(K, {objs[0]}, light)) : count(img);
  // Too much occluded: drop front clutter, last first, until enough is visible.
  while (full > 0 && count(img) < o_.min_visib * full) {
    const auto it = std::find_if(objs.rbegin(), objs.rend(), [](const Placed& p) { return p.front; });
    if (it == objs.rend()) break;
    objs.erase(std::next(it).base());
    img = render(K, objs, light);
  }
  // The main object's pixels, without those an occluding patch covers.
  const auto box_of = [&](const cv::Mat* cover, double* visible) {
    int x0 = o_.size, y0 = o_.size, x1 = -1, y1 = -1, n = 0;
    for (int y = 0; y < o_.size; ++y)
      for (int x = 0; x < o_.size; ++x)
        if (img.label[static_cast<size_t>(y) * o_.size + x] == 1 && !(cover && cover->at<uchar>(y, x))) {
          x0 = std::min(x0, x), y0 = std::min(y0, y), x1 = std::max(x1, x), y1 = std::max(y1, y), ++n;
        }
    if (visible) *visible = n;
    return glm::ivec4(x0, y0, x1, y1);
  };
  double visible = 0;
  glm::ivec4 b = box_of(nullptr, &visible);
  // With probability patch_fraction a textured patch occludes the object, up to 3 tries to keep
  // min_visib of it visible.
  std::optional<Patch> occluder;
  if (b.z >= 0 && rng.chance(o_.patch_fraction)) {
    for (int attempt = 0; attempt < 3 && !occluder; ++attempt) {
      Patch p = patch(rng, cvrng, glm::dvec4(b.x, b.y, b.z + 1, b.w + 1));
      double v = 0;
      const glm::ivec4 pb = box_of(&p.mask, &v);
      if (pb.z >= 0 && v >= o_.min_visib * full) occluder = std::move(p), b = pb, visible = v;
    }
  }
  lab.obj_id = 0;
  if (b.z >= 0) {
    lab.xmin = b.x, lab.ymin = b.y, lab.xmax = b.z + 1, lab.ymax = b.w + 1;
    lab.bin = aspect_bin(lab.xmax - lab.xmin, lab.ymax - lab.ymin, {kAspectLog2Centres.begin(), kAspectLog2Centres.end()});
    lab.visib = full > 0 ? visible / full : 0;
    lab.fill = std::max(lab.xmax - lab.xmin, lab.ymax - lab.ymin) / S;
  }
  finish(rng, cvrng, img, K, light, occluder ? &*occluder : nullptr, bgr);
  return lab;
}

}  // namespace

std::vector<TrainObject> find_train_objects(const std::vector<fs::path>& folders, const std::vector<int>& id_offsets) {
  if (!id_offsets.empty() && id_offsets.size() != folders.size())
    throw Error("give one id offset per models folder (" + std::to_string(folders.size()) + " folders, " +
                std::to_string(id_offsets.size()) + " offsets)");
  std::vector<TrainObject> out;
  std::set<int> ids;
  const std::regex name(R"(obj_(\d{6})\.(glb|gltf|ply))");
  for (size_t f = 0; f < folders.size(); ++f) {
    if (!fs::is_directory(folders[f])) throw Error(folders[f].string() + ": not a folder");
    std::map<int, ModelInfo> info;
    if (fs::exists(folders[f] / "models_info.json")) info = read_models_info(folders[f] / "models_info.json");
    std::map<int, fs::path> found;
    for (const auto& e : fs::directory_iterator(folders[f])) {
      std::smatch m;
      const std::string file = e.path().filename().string();
      if (std::regex_match(file, m, name)) found.emplace(std::stoi(m[1]), e.path());
    }
    if (found.empty()) throw Error(folders[f].string() + ": no obj_XXXXXX.{glb,gltf,ply} models");
    const int offset = id_offsets.empty() ? 0 : id_offsets[f];
    for (const auto& [id, path] : found) {
      TrainObject t{id + offset, "", path};
      t.name = info.count(id) && !info[id].name.empty() ? info[id].name : folders[f].parent_path().filename().string() + "/obj_" + bop_id6(id);
      if (!ids.insert(t.obj_id).second)
        throw Error(path.string() + ": object id " + std::to_string(t.obj_id) +
                    " is already taken by another folder; give --id-offsets so that ids differ");
      out.push_back(t);
    }
  }
  return out;
}

std::vector<fs::path> find_photos(const std::vector<fs::path>& places) {
  const auto is_image = [](const fs::path& p) {
    const std::string ext = lower_extension(p);
    return ext == ".jpg" || ext == ".jpeg" || ext == ".png" || ext == ".pat";
  };
  std::vector<fs::path> out;
  for (const fs::path& place : places) {
    if (fs::is_regular_file(place)) {
      if (!is_image(place)) throw Error(place.string() + ": not a .jpg, .jpeg, .png or .pat image");
      out.push_back(place);
      continue;
    }
    if (!fs::is_directory(place)) throw Error(place.string() + ": no such folder or image (photographs for the training backgrounds)");
    std::vector<fs::path> found;
    for (const auto& e : fs::recursive_directory_iterator(place))
      if (e.is_regular_file() && is_image(e.path())) found.push_back(e.path());
    if (found.empty()) throw Error(place.string() + ": no .jpg, .jpeg, .png or .pat images");
    std::sort(found.begin(), found.end());
    out.insert(out.end(), found.begin(), found.end());
  }
  return out;
}

void make_train_data(const TrainDataOptions& o, const fs::path& out,
                     const std::function<void(const TrainDataProgress&)>& progress) {
  if (o.objects.empty()) throw Error("training data: no objects");
  if (o.per_class < 0 || o.background < 0 || o.per_class + o.background == 0)
    throw Error("training data: per_class and background must be >= 0 and not both 0");
  if (o.size < 32 || o.size > 1024) throw Error("training data: size must be in [32, 1024], got " + std::to_string(o.size));
  if (!(o.fill_min > 0 && o.fill_min <= o.fill_max && o.fill_max <= 1.0))
    throw Error("training data: need 0 < fill_min <= fill_max <= 1");
  if (o.clutter_max < 0) throw Error("training data: clutter_max must be >= 0");
  if (fs::exists(out / "dataset.json")) throw Error(out.string() + ": already holds a dataset.json; give a new folder");
  std::error_code ec;
  fs::create_directories(out / "images", ec);
  if (ec) throw Error(out.string() + ": cannot create folder (" + ec.message() + ")");
  std::vector<Model> models;
  for (const TrainObject& t : o.objects) {
    Model m{load_mesh(t.model), {}};
    m.sphere = bounding_sphere(m.mesh);
    models.push_back(std::move(m));
  }
  if (!(o.photo_fraction >= 0 && o.photo_fraction <= 1) || !(o.patch_fraction >= 0 && o.patch_fraction <= 1))
    throw Error("training data: photo_fraction and patch_fraction must be in [0, 1]");
  std::vector<cv::Mat> photos;
  for (const fs::path& f : o.photos) photos.push_back(read_photo(f));
  Generator gen(o, std::move(models), std::move(photos));
  if (!o.scenes.empty()) {
    if (!(o.scene_fraction >= 0 && o.scene_fraction <= 1)) throw Error("training data: scene_fraction must be in [0, 1]");
    gen.scenes = std::make_unique<SceneSource>(o.scenes);
  }
  const int K = static_cast<int>(o.objects.size());
  const int total = K * o.per_class + o.background;
  std::ofstream csv(out / "labels.csv");
  if (!csv) throw Error((out / "labels.csv").string() + ": cannot write");
  csv << "file,class,obj_id,aspect_bin,xmin,ymin,xmax,ymax,visib_fract,fill,source,scene\n";
  for (int i = 0; i < total; ++i) {
    const int cls = i < K * o.per_class ? i / o.per_class + 1 : 0;
    cv::Mat bgr;
    Label lab = gen.make(i, cls, bgr);
    if (cls > 0) lab.obj_id = o.objects[static_cast<size_t>(cls - 1)].obj_id;
    const std::string file = "images/" + bop_id6(i) + ".png";
    if (!cv::imwrite((out / file).string(), bgr)) throw Error((out / file).string() + ": cannot write");
    char line[256];
    std::snprintf(line, sizeof line, "%s,%d,%d,%d,%d,%d,%d,%d,%.4f,%.4f,%s,%d\n", file.c_str(), lab.cls, lab.obj_id, lab.bin,
                  lab.xmin, lab.ymin, lab.xmax, lab.ymax, lab.visib, lab.fill, lab.scene ? "scene" : "render",
                  lab.scene ? lab.scene_id : -1);
    csv << line;
    if (progress) progress({i + 1, total});
  }
  nlohmann::json j;
  j["generator"] = "sand make-train-data";
  j["size"] = o.size;
  j["seed"] = o.seed;
  j["per_class"] = o.per_class;
  j["background"] = o.background;
  j["images"] = total;
  j["fill"] = {o.fill_min, o.fill_max};
  j["centre_jitter"] = o.centre_jitter;
  j["clutter_max"] = o.clutter_max;
  j["min_visib"] = o.min_visib;
  j["aspect_log2_centres"] = std::vector<double>(kAspectLog2Centres.begin(), kAspectLog2Centres.end());
  j["renderer"] = "cpu_render_color";
  j["photo_fraction"] = o.photos.empty() ? 0.0 : o.photo_fraction;
  j["patch_fraction"] = o.patch_fraction;
  for (const fs::path& f : o.photos) j["photos"].push_back(f.string());
  if (!o.scenes.empty()) {
    j["scenes"] = o.scenes.string();  // as given (train_detector.sh gives a path relative to its run folder)
    j["scene_fraction"] = o.scene_fraction;
  }
  for (int k = 0; k < K; ++k)
    j["classes"].push_back({{"index", k + 1}, {"obj_id", o.objects[static_cast<size_t>(k)].obj_id},
                            {"name", o.objects[static_cast<size_t>(k)].name}, {"model", o.objects[static_cast<size_t>(k)].model.string()}});
  std::ofstream(out / "dataset.json") << j.dump(1) << "\n";
}

}  // namespace sand::detector
