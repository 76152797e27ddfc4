#include "holdsite/vision/rescore.hpp"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <map>
#include <memory>
#include <sstream>

#include "holdsite/vision/holdsite.hpp"
#include "holdsite/error.hpp"
#include "holdsite/models.hpp"
#include "holdsite/units.hpp"

namespace holdsite {

namespace {

// Just enough JSON for a filter file: objects, arrays, numbers, strings, true/false/null.
struct Json {
  enum class T { Null, Bool, Num, Str, Arr, Obj } t = T::Null;
  double num = 0;
  bool b = false;
  std::string str;
  std::vector<Json> arr;
  std::map<std::string, Json> obj;
  const Json* get(const std::string& k) const {
    auto it = obj.find(k);
    return t == T::Obj && it != obj.end() ? &it->second : nullptr;
  }
};

class JsonParser {
 public:
  JsonParser(const std::string& s, const std::string& path) : s_(s), path_(path) {}
  Json parse() {
    Json v = value(0);
    ws();
    if (i_ != s_.size()) fail("trailing characters");
    return v;
  }

 private:
  [[noreturn]] void fail(const std::string& what) {
    throw ConfigError(path_ + ": not a holdsite filter file (JSON error at byte " + std::to_string(i_) + ": " + what + ")");
  }
  void ws() {
    while (i_ < s_.size() && std::isspace(static_cast<unsigned char>(s_[i_]))) ++i_;
  }
  bool eat(char c) {
    ws();
    if (i_ < s_.size() && s_[i_] == c) return ++i_, true;
    return false;
  }
  std::string string() {
    if (!eat('"')) fail("expected a string");
    std::string out;
    while (i_ < s_.size() && s_[i_] != '"') {
      if (s_[i_] == '\\') {
        if (++i_ >= s_.size()) fail("bad escape");
        const char e = s_[i_];
        out += e == 'n' ? '\n' : e == 't' ? '\t' : e == 'u' ? '?' : e;
        if (e == 'u') i_ += 4;
        ++i_;
      } else {
        out += s_[i_++];
      }
    }
    if (i_ >= s_.size()) fail("unterminated string");
    ++i_;
    return out;
  }
  Json value(int depth) {
    if (depth > 32) fail("nested too deeply");
    ws();
    if (i_ >= s_.size()) fail("unexpected end");
    Json v;
    const char c = s_[i_];
    if (c == '{') {
      ++i_;
      v.t = Json::T::Obj;
      if (eat('}')) return v;
      do {
        ws();
        std::string k = string();
        if (!eat(':')) fail("expected ':'");
        v.obj[k] = value(depth + 1);
      } while (eat(','));
      if (!eat('}')) fail("expected '}'");
    } else if (c == '[') {
      ++i_;
      v.t = Json::T::Arr;
      if (eat(']')) return v;
      do v.arr.push_back(value(depth + 1));
      while (eat(','));
      if (!eat(']')) fail("expected ']'");
    } else if (c == '"') {
      v.t = Json::T::Str;
      v.str = string();
    } else if (s_.compare(i_, 4, "true") == 0) {
      v.t = Json::T::Bool, v.b = true, i_ += 4;
    } else if (s_.compare(i_, 5, "false") == 0) {
      v.t = Json::T::Bool, i_ += 5;
    } else if (s_.compare(i_, 4, "null") == 0) {
      i_ += 4;
    } else {
      const char* start = s_.c_str() + i_;
      char* end = nullptr;
      v.num = std::strtod(start, &end);
      if (end == start) fail("unexpected character '" + std::string(1, c) + "'");
      v.t = Json::T::Num;
      i_ += static_cast<std::size_t>(end - start);
    }
    return v;
  }
  const std::string& s_;
  std::string path_;
  std::size_t i_ = 0;
};

int positive_int(const Json* j, const std::string& path, const std::string& name) {
  if (!j || j->t != Json::T::Num || j->num != std::floor(j->num) || j->num < 1 || j->num > 1e6)
    throw ConfigError(path + ": " + name + " must be a positive integer");
  return static_cast<int>(j->num);
}

}  // namespace

FilterFile read_filter_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw ConfigError(path + ": cannot open the filter file (no such file, or not readable)");
  std::stringstream ss;
  ss << in.rdbuf();
  const std::string text = ss.str();
  const Json doc = JsonParser(text, path).parse();
  const Json* fmt = doc.get("format");
  if (!fmt || fmt->t != Json::T::Str || fmt->str != "holdsite-filter")
    throw ConfigError(path + ": not a holdsite filter file (expected \"format\": \"holdsite-filter\")");
  const Json* ver = doc.get("version");
  if (!ver || ver->t != Json::T::Num || ver->num != 1)
    throw ConfigError(path + ": filter file version is not 1 (this holdsite reads version 1)");
  FilterFile f;
  f.path = path;
  if (const Json* p = doc.get("part"); p && p->t == Json::T::Str) f.part = p->str;
  if (const Json* s = doc.get("score"); s && s->t == Json::T::Str) f.score = rescore_score_from_string(s->str);
  const Json* pj = doc.get("pj");
  if (!pj || pj->t != Json::T::Obj) throw ConfigError(path + ": missing the \"pj\" object (W, Lm, Lp)");
  f.W = positive_int(pj->get("W"), path, "pj.W");
  f.Lm = positive_int(pj->get("Lm"), path, "pj.Lm");
  f.Lp = positive_int(pj->get("Lp"), path, "pj.Lp");
  const Json* t = doc.get("template");
  if (!t || t->t != Json::T::Obj) throw ConfigError(path + ": missing the \"template\" object (rows, cols, data)");
  f.rows = positive_int(t->get("rows"), path, "template.rows");
  f.cols = positive_int(t->get("cols"), path, "template.cols");
  const Json* data = t->get("data");
  const std::size_t n = static_cast<std::size_t>(f.rows) * static_cast<std::size_t>(f.cols);
  if (!data || data->t != Json::T::Arr || data->arr.size() != n)
    throw ConfigError(path + ": template.data must hold rows × cols = " + std::to_string(n) + " numbers, got " +
                      (data && data->t == Json::T::Arr ? std::to_string(data->arr.size()) : std::string("none")));
  f.templ.reserve(n);
  bool nonzero = false;
  for (const Json& v : data->arr) {
    if (v.t != Json::T::Num || !std::isfinite(v.num)) throw ConfigError(path + ": template.data holds a value that is not a finite number");
    nonzero |= v.num != 0.0;
    f.templ.push_back(v.num);
  }
  if (!nonzero) throw ConfigError(path + ": template is all zeros");
  return f;
}

RescoreScore rescore_score_from_string(const std::string& name) {
  if (name == "ncc") return RescoreScore::NCC;
  if (name == "mf") return RescoreScore::MF;
  throw ConfigError("rescore score must be \"ncc\" or \"mf\", got \"" + name + "\"");
}

const char* to_string(RescoreScore s) { return s == RescoreScore::NCC ? "ncc" : "mf"; }

void RescoreConfig::validate() const {
  if (filter.empty()) throw ConfigError("rescore.filter is empty: \"designed\", \"none\" or a filter file's path");
  if (parts.empty()) throw ConfigError("rescore.parts names no part type");
  for (std::size_t i = 0; i < parts.size(); ++i) {
    if (!models::find_part(parts[i])) {
      std::string known;
      for (const models::PartSection* p : models::kParts) known += std::string(known.empty() ? "" : ", ") + p->name;
      throw ConfigError("rescore.parts: unknown part type \"" + parts[i] + "\"; expected some of " + known);
    }
    for (std::size_t j = 0; j < i; ++j)
      if (parts[j] == parts[i]) throw ConfigError("rescore.parts names \"" + parts[i] + "\" twice");
  }
  if (parts.size() > kMaxRescoreFilters)
    throw ConfigError("rescore.parts names " + std::to_string(parts.size()) + " part types, at most " + std::to_string(kMaxRescoreFilters));
  if (!enabled()) return;
  if (candidates < 1 || candidates > 16)
    throw ConfigError("rescore.candidates must be in 1..16, got " + std::to_string(candidates));
  if (designed()) {
    // The detector is built before the cameras are calibrated, and a mixed bin has no one window.
    if (pj_sizes) throw ConfigError("rescore.pj_sizes needs a filter file; the designed filters' windows are known only after calibration");
    return;
  }
  if (file.rows < 1 || file.templ.empty()) throw ConfigError("rescore.filter: the filter file \"" + filter + "\" was not loaded");
}

Rescorer::Rescorer(const std::vector<double>& templ, int rows, int cols, RescoreScore score)
    : rows_(rows), cols_(cols), kind_(score), h_(templ) {
  if (rows < 1 || cols < 1 || templ.size() != static_cast<std::size_t>(rows) * static_cast<std::size_t>(cols))
    throw ConfigError("rescore template must be rows × cols values");
  if (rows > 255 || cols > 255) throw ConfigError("rescore template is larger than 255 × 255");
  double mean = 0;
  for (double v : h_) mean += v;
  mean /= static_cast<double>(h_.size());
  if (kind_ == RescoreScore::NCC) {
    for (double& v : h_) v -= mean, h_norm_ += v * v;
    h_norm_ = std::sqrt(h_norm_);
  } else {
    for (double v : h_) h_norm_ += std::abs(v);
  }
  if (!(h_norm_ > 0)) throw ConfigError(kind_ == RescoreScore::NCC ? "rescore template is flat (no contrast to correlate)"
                                                                   : "rescore template is all zeros");
  patch_.assign(h_.size(), 0.0);
}

namespace {

// The image at (x, y) + u·(c, s) + v·(−s, c), bilinear, reads beyond the image taking the edge
// pixel: how the patch and the section check both read a candidate.
template <typename View>
double sample_rotated(const View& image, double x, double y, double c, double s, double u, double v) {
  const int W = image.width, H = image.height;
  const auto px = [&](int xx, int yy) {
    xx = xx < 0 ? 0 : (xx >= W ? W - 1 : xx);
    yy = yy < 0 ? 0 : (yy >= H ? H - 1 : yy);
    return static_cast<double>(image.row(yy)[xx]);
  };
  const double X = x + u * c - v * s, Y = y + u * s + v * c;
  const double fx0 = std::floor(X), fy0 = std::floor(Y);
  const int x0 = static_cast<int>(fx0), y0 = static_cast<int>(fy0);
  const double fx = X - fx0, fy = Y - fy0;
  return (1 - fx) * (1 - fy) * px(x0, y0) + fx * (1 - fy) * px(x0 + 1, y0) + (1 - fx) * fy * px(x0, y0 + 1) +
         fx * fy * px(x0 + 1, y0 + 1);
}

}  // namespace

void Rescorer::set_jaw_check(int W, int Lm, int Lp, double min_clearance) {
  if (!(min_clearance >= 0) || !std::isfinite(min_clearance))
    throw ConfigError("the jaw check's clearance must be a number >= 0, got " + std::to_string(min_clearance));
  if (W < 1 || Lm < 1 || Lp < 1 || W > rows_ || Lp + 2 * Lm > cols_ || (rows_ - W) % 2 || (cols_ - Lp - 2 * Lm) % 2)
    throw ConfigError("the jaw check's window (" + std::to_string(W) + ", " + std::to_string(Lm) + ", " + std::to_string(Lp) +
                      ") is not centred in the " + std::to_string(rows_) + " × " + std::to_string(cols_) + " template");
  jaw_r0_ = (rows_ - W) / 2, jaw_W_ = W, jaw_c0_ = (cols_ - Lp - 2 * Lm) / 2, jaw_Lm_ = Lm, jaw_Lp_ = Lp;
  jaw_min_ = min_clearance;
}

void Rescorer::set_section_check(int half_rows, double max_drop) {
  if (half_rows < 0 || half_rows > 255) throw ConfigError("the section check's half length must be 0..255 rows, got " + std::to_string(half_rows));
  if (!(max_drop >= 0) || !std::isfinite(max_drop))
    throw ConfigError("the section check's drop must be a number >= 0, got " + std::to_string(max_drop));
  if (half_rows > 0 && jaw_W_ == 0) throw ConfigError("the section check needs the jaw window (set_jaw_check first)");
  section_half_ = half_rows, section_drop_ = max_drop;
}

template <typename View>
bool Rescorer::section_continues(const View& image, double x, double y, double c, double s) {
  // Row by row along the section, each the mean of the plus band's columns, sampled as the patch
  // is: no buffer, so nothing is allocated per candidate.
  const double cu = (cols_ - 1) / 2.0;
  const int j0 = jaw_c0_ + jaw_Lm_, half_w = (jaw_W_ - 1) / 2;
  double centre = 0, lowest = 1e300;
  for (int v = -section_half_; v <= section_half_; ++v) {
    double row = 0;
    for (int j = j0; j < j0 + jaw_Lp_; ++j) row += sample_rotated(image, x, y, c, s, j - cu, v);
    if (std::abs(v) <= half_w) centre += row;
    lowest = std::min(lowest, row / jaw_Lp_);
  }
  ops_ += static_cast<std::uint64_t>(2 * section_half_ + 1) * static_cast<std::uint64_t>(jaw_Lp_) * 10 + 10;
  return centre / (static_cast<double>(jaw_W_) * jaw_Lp_) - lowest <= section_drop_;
}

bool Rescorer::jaws_clear() const {
  double plus = 0, jaw = -1e300;
  for (int i = jaw_r0_; i < jaw_r0_ + jaw_W_; ++i) {
    const double* row = patch_.data() + static_cast<std::size_t>(i) * cols_ + jaw_c0_;
    for (int j = 0; j < jaw_Lm_; ++j) jaw = std::max({jaw, row[j], row[jaw_Lm_ + jaw_Lp_ + j]});
    for (int j = jaw_Lm_; j < jaw_Lm_ + jaw_Lp_; ++j) plus += row[j];
  }
  plus /= static_cast<double>(jaw_W_) * jaw_Lp_;
  return plus - jaw >= jaw_min_;
}

double Rescorer::score(Gray8View image, double x, double y, double angle_deg) { return score_view(image, x, y, angle_deg); }
double Rescorer::score(Gray16View image, double x, double y, double angle_deg) { return score_view(image, x, y, angle_deg); }

template <typename View>
double Rescorer::score_view(const View& image, double x, double y, double angle_deg) {
  if (!enabled() || image.empty()) return 0.0;
  const double t = deg_to_rad(angle_deg);
  const double c = std::cos(t), s = std::sin(t);
  const double cu = (cols_ - 1) / 2.0, cv = (rows_ - 1) / 2.0;
  double sum = 0;
  std::size_t k = 0;
  for (int i = 0; i < rows_; ++i) {
    const double v = i - cv;
    for (int j = 0; j < cols_; ++j, ++k) {
      const double b = sample_rotated(image, x, y, c, s, j - cu, v);
      patch_[k] = b;
      sum += b;
    }
  }
  const std::size_t n = patch_.size();
  ops_ += 10 * n + 40;
  double out = 0;
  if (kind_ == RescoreScore::MF) {
    double acc = 0;
    for (std::size_t q = 0; q < n; ++q) acc += h_[q] * patch_[q];
    out = acc / h_norm_;
    ops_ += 2 * n;
  } else {
    const double mean = sum / static_cast<double>(n);
    double acc = 0, e = 0;
    for (std::size_t q = 0; q < n; ++q) {
      const double b = patch_[q] - mean;
      acc += h_[q] * b;  // h is zero-mean, so Σ h (b − b̄) = Σ h b; the centring is for e
      e += b * b;
    }
    out = e > 1e-12 ? acc / (h_norm_ * std::sqrt(e)) : 0.0;
    ops_ += 5 * n;
  }
  if (jaw_min_ > 0) {
    ops_ += static_cast<std::uint64_t>(jaw_W_) * (2 * jaw_Lm_ + jaw_Lp_) + 10;
    if (!jaws_clear()) out -= 2.0;
  }
  if (section_half_ > 0 && !section_continues(image, x, y, c, s)) out -= 2.0;
  return out;
}

void Rescorer::rerank(Holdsite* sites, int n) {
  for (int i = 0; i < n; ++i) sites[i].pj_rank = sites[i].rank;
  for (int i = 1; i < n; ++i) {
    const Holdsite h = sites[i];
    int j = i - 1;
    while (j >= 0 && sites[j].score < h.score) {
      sites[j + 1] = sites[j];
      --j;
    }
    sites[j + 1] = h;
  }
  for (int i = 0; i < n; ++i) sites[i].rank = i + 1;
}

}  // namespace holdsite
