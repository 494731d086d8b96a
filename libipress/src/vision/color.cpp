#include "ipress/vision/color.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <string>
#include <vector>

#if defined(__AVX512F__)
#include <immintrin.h>
#endif

#include "ipress/base/error.h"
#include "ipress/base/threads.h"

namespace ipress::vision {
namespace {

int64_t num_images(const Tensor& img, const char* who) {
  if (!img.defined() || img.ndim() < 3 || img.dim(-3) != 3)
    throw Error(std::string(who) + ": expected RGB images (...,3,H,W), got " + shape_str(img));
  return img.numel() / (3 * img.dim(-2) * img.dim(-1));
}

inline float clamp01(float v) { return std::min(1.f, std::max(0.f, v)); }
inline float blend(float a, float b, float f) { return clamp01(f * a + (1.f - f) * b); }
inline float gray(float r, float g, float b) { return 0.2989f * r + 0.587f * g + 0.114f * b; }

// One image (3, hw) at p -> o (may alias).
void brightness1(const float* p, float* o, int64_t hw, float f) {
  for (int64_t i = 0; i < 3 * hw; ++i) o[i] = blend(p[i], 0.f, f);
}

void contrast1(const float* p, float* o, int64_t hw, float f) {
  double s = 0.0;  // torch.mean in float32 uses pairwise sums; double keeps us within 1e-7 of it
  for (int64_t i = 0; i < hw; ++i) s += gray(p[i], p[hw + i], p[2 * hw + i]);
  const float m = float(s / double(hw));
  for (int64_t i = 0; i < 3 * hw; ++i) o[i] = blend(p[i], m, f);
}

void saturation1(const float* p, float* o, int64_t hw, float f) {
  for (int64_t i = 0; i < hw; ++i) {
    const float g = gray(p[i], p[hw + i], p[2 * hw + i]);
    for (int c = 0; c < 3; ++c) o[c * hw + i] = blend(p[c * hw + i], g, f);
  }
}

// hue1 is torchvision's _rgb2hsv / _hsv2rgb pixel by pixel, 16 pixels at a time, with the float
// operations of the per-pixel form this replaced, in its order: std::max / std::min as their
// selects, 1 - s * fr fused as GCC fused it there, and s * (1 - fr) and h * 6 rounded on their own
// as there (the _round_ multiplies keep GCC from contracting them into the next subtraction). The
// unit test keeps the per-pixel form and compares bit for bit. The hue's modulo 1 of h / 6 + 1,
// which lies in [5/6, 11/6] for any finite pixel (h in [-1, 5]), is exactly fmod's: x - 1 for
// x >= 1 (exact there), else x. torchvision's sector table, indexed by k = floor(6 h) mod 6, is a
// chain of selects. Without AVX-512 the per-pixel form itself runs.
void hue1(const float* p, float* o, int64_t hw, float hue) {
  int64_t i = 0;
#if defined(__AVX512F__)
  const __m512 zero = _mm512_setzero_ps(), one = _mm512_set1_ps(1.f), two = _mm512_set1_ps(2.f),
               four = _mm512_set1_ps(4.f), six = _mm512_set1_ps(6.f), vhue = _mm512_set1_ps(hue);
  // std::max(a, b) = a < b ? b : a; std::min(a, b) = b < a ? b : a
  const auto vmax = [](__m512 a, __m512 b) { return _mm512_mask_blend_ps(_mm512_cmp_ps_mask(a, b, _CMP_LT_OQ), a, b); };
  const auto vmin = [](__m512 a, __m512 b) { return _mm512_mask_blend_ps(_mm512_cmp_ps_mask(b, a, _CMP_LT_OQ), a, b); };
  const auto vclamp01 = [&](__m512 v) { return vmin(one, vmax(zero, v)); };
  const auto vfloor = [](__m512 v) { return _mm512_roundscale_ps(v, _MM_FROUND_TO_NEG_INF | _MM_FROUND_NO_EXC); };
  // a product rounded on its own (GCC contracts a plain _mm512_mul_ps into a following subtraction)
  const auto mul_alone = [](__m512 a, __m512 b) {
    return _mm512_mul_round_ps(a, b, _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC);
  };
  const auto eq = [](__m512 a, __m512 b) { return _mm512_cmp_ps_mask(a, b, _CMP_EQ_OQ); };
  for (; i < hw; i += 16) {
    const __mmask16 m = static_cast<__mmask16>(hw - i >= 16 ? 0xFFFFu : (1u << (hw - i)) - 1u);
    const __m512 r = _mm512_maskz_loadu_ps(m, p + i), g = _mm512_maskz_loadu_ps(m, p + hw + i),
                 b = _mm512_maskz_loadu_ps(m, p + 2 * hw + i);
    const __m512 maxc = vmax(r, vmax(g, b)), minc = vmin(r, vmin(g, b));
    const __mmask16 eqc = eq(maxc, minc);
    const __m512 cr = _mm512_sub_ps(maxc, minc);
    const __m512 s = _mm512_div_ps(cr, _mm512_mask_blend_ps(eqc, maxc, one));
    const __m512 div = _mm512_mask_blend_ps(eqc, cr, one);
    const __m512 rc = _mm512_div_ps(_mm512_sub_ps(maxc, r), div), gc = _mm512_div_ps(_mm512_sub_ps(maxc, g), div),
                 bc = _mm512_div_ps(_mm512_sub_ps(maxc, b), div);
    const __m512 hr = _mm512_sub_ps(bc, gc), hg = _mm512_sub_ps(_mm512_add_ps(two, rc), bc),
                 hb = _mm512_sub_ps(_mm512_add_ps(four, gc), rc);
    __m512 h = _mm512_mask_blend_ps(eq(maxc, r), _mm512_mask_blend_ps(eq(maxc, g), hb, hg), hr);
    h = _mm512_add_ps(_mm512_div_ps(h, six), one);
    h = _mm512_mask_sub_ps(h, _mm512_cmp_ps_mask(h, one, _CMP_GE_OQ), h, one);
    h = _mm512_add_ps(h, vhue);
    h = _mm512_sub_ps(h, vfloor(h));
    h = _mm512_mask_blend_ps(_mm512_cmp_ps_mask(h, one, _CMP_GE_OQ), h, zero);
    const __m512 v = maxc;
    const __m512 h6 = mul_alone(h, six), fi = vfloor(h6), fr = _mm512_sub_ps(h6, fi);
    const __m512 pp = vclamp01(_mm512_mul_ps(v, _mm512_sub_ps(one, s)));
    const __m512 q = vclamp01(_mm512_mul_ps(v, _mm512_fnmadd_ps(s, fr, one)));
    const __m512 t = vclamp01(_mm512_mul_ps(v, _mm512_sub_ps(one, mul_alone(s, _mm512_sub_ps(one, fr)))));
    const __mmask16 k1 = eq(fi, one), k2 = eq(fi, two), k3 = eq(fi, _mm512_set1_ps(3.f)), k4 = eq(fi, four),
                    k5 = eq(fi, _mm512_set1_ps(5.f));
    // sectors (v,t,p) (q,v,p) (p,v,t) (p,q,v) (t,p,v) (v,p,q); fi = 6 (h * 6 rounded up) is sector 0
    __m512 orr = _mm512_mask_blend_ps(k4, v, t);
    orr = _mm512_mask_blend_ps(k2 | k3, orr, pp);
    orr = _mm512_mask_blend_ps(k1, orr, q);
    __m512 og = _mm512_mask_blend_ps(k4 | k5, t, pp);
    og = _mm512_mask_blend_ps(k3, og, q);
    og = _mm512_mask_blend_ps(k1 | k2, og, v);
    __m512 ob = _mm512_mask_blend_ps(k5, pp, q);
    ob = _mm512_mask_blend_ps(k3 | k4, ob, v);
    ob = _mm512_mask_blend_ps(k2, ob, t);
    _mm512_mask_storeu_ps(o + i, m, orr);
    _mm512_mask_storeu_ps(o + hw + i, m, og);
    _mm512_mask_storeu_ps(o + 2 * hw + i, m, ob);
  }
#endif
  for (; i < hw; ++i) {  // the per-pixel form (builds without AVX-512)
    const float r = p[i], g = p[hw + i], b = p[2 * hw + i];
    const float maxc = std::max(r, std::max(g, b)), minc = std::min(r, std::min(g, b));
    const bool eqc = maxc == minc;
    const float cr = maxc - minc;
    const float s = cr / (eqc ? 1.f : maxc);
    const float div = eqc ? 1.f : cr;
    const float rc = (maxc - r) / div, gc = (maxc - g) / div, bc = (maxc - b) / div;
    float h;
    if (maxc == r) h = bc - gc;
    else if (maxc == g) h = 2.f + rc - bc;
    else h = 4.f + gc - rc;
    h = std::fmod(h / 6.f + 1.f, 1.f);
    // H + hue, Python-style modulo 1
    h = h + hue;
    h = h - std::floor(h);
    if (h >= 1.f) h = 0.f;
    const float v = maxc;
    const float fi = std::floor(h * 6.f);
    const float fr = h * 6.f - fi;
    int k = int(fi) % 6;
    if (k < 0) k += 6;
    const float pp = clamp01(v * (1.f - s)), q = clamp01(v * (1.f - s * fr)), t = clamp01(v * (1.f - s * (1.f - fr)));
    const std::array<std::array<float, 3>, 6> table = {{{v, t, pp}, {q, v, pp}, {pp, v, t}, {pp, q, v}, {t, pp, v}, {v, pp, q}}};
    o[i] = table[k][0];
    o[hw + i] = table[k][1];
    o[2 * hw + i] = table[k][2];
  }
}

void sharpness1(const float* p, float* o, int64_t h, int64_t w, float f) {
  const int64_t hw = h * w;
  std::vector<float> deg(p, p + 3 * hw);
  if (h > 2 && w > 2)
    for (int c = 0; c < 3; ++c)
      for (int64_t y = 1; y < h - 1; ++y)
        for (int64_t x = 1; x < w - 1; ++x) {
          const float* q = p + c * hw;
          float s = 0.f;
          for (int dy = -1; dy <= 1; ++dy)
            for (int dx = -1; dx <= 1; ++dx) s += q[(y + dy) * w + x + dx] * ((dy == 0 && dx == 0) ? 5.f : 1.f) / 13.f;
          deg[c * hw + y * w + x] = s;
        }
  for (int64_t i = 0; i < 3 * hw; ++i) o[i] = blend(p[i], deg[i], f);
}

template <class F>
Tensor per_image(const Tensor& img, const char* who, F fn) {
  const int64_t n = num_images(img, who);
  const int64_t hw = img.dim(-2) * img.dim(-1);
  Tensor out = img.clone();
  for (int64_t i = 0; i < n; ++i) fn(out.data() + i * 3 * hw, hw);
  return out;
}

}  // namespace

Tensor rgb_to_grayscale(const Tensor& img) {
  const int64_t n = num_images(img, "rgb_to_grayscale");
  const int64_t hw = img.dim(-2) * img.dim(-1);
  Shape s = img.shape();
  s[s.size() - 3] = 1;
  Tensor out = empty(s);
  for (int64_t k = 0; k < n; ++k) {
    const float* p = img.data() + k * 3 * hw;
    for (int64_t i = 0; i < hw; ++i) out.data()[k * hw + i] = gray(p[i], p[hw + i], p[2 * hw + i]);
  }
  return out;
}

Tensor adjust_brightness(const Tensor& img, float f) {
  if (f < 0) throw Error("adjust_brightness: factor must be non-negative");
  return per_image(img, "adjust_brightness", [f](float* p, int64_t hw) { brightness1(p, p, hw, f); });
}
Tensor adjust_contrast(const Tensor& img, float f) {
  if (f < 0) throw Error("adjust_contrast: factor must be non-negative");
  return per_image(img, "adjust_contrast", [f](float* p, int64_t hw) { contrast1(p, p, hw, f); });
}
Tensor adjust_saturation(const Tensor& img, float f) {
  if (f < 0) throw Error("adjust_saturation: factor must be non-negative");
  return per_image(img, "adjust_saturation", [f](float* p, int64_t hw) { saturation1(p, p, hw, f); });
}
Tensor adjust_hue(const Tensor& img, float h) {
  if (h < -0.5f || h > 0.5f) throw Error("adjust_hue: hue_factor " + std::to_string(h) + " outside [-0.5, 0.5]");
  return per_image(img, "adjust_hue", [h](float* p, int64_t hw) { hue1(p, p, hw, h); });
}
Tensor adjust_sharpness(const Tensor& img, float f) {
  if (f < 0) throw Error("adjust_sharpness: factor must be non-negative");
  const int64_t h = img.defined() && img.ndim() >= 2 ? img.dim(-2) : 0, w = img.defined() && img.ndim() >= 2 ? img.dim(-1) : 0;
  if (img.defined() && img.ndim() >= 3 && (h <= 2 || w <= 2)) return img.clone();
  return per_image(img, "adjust_sharpness", [f, h, w](float* p, int64_t) { sharpness1(p, p, h, w, f); });
}

Tensor color_jitter(const Tensor& images, const ColorJitterOptions& o, Generator& gen, const RowSlice& slice) {
  if (o.brightness < 0 || o.contrast < 0 || o.saturation < 0 || o.hue < 0 || o.hue > 0.5f || o.sharpness < 0)
    throw Error("color_jitter: strengths must be >= 0 and hue <= 0.5");
  const int64_t n = num_images(images, "color_jitter");
  const int64_t h = images.dim(-2), w = images.dim(-1), hw = h * w;
  // all draws first, image by image (the draw order of torchvision's ColorJitter, then the
  // sharpness factor), so the result does not depend on the thread count
  struct Draw {
    std::array<int, 4> order;
    float fb, fc, fs, fh, fsharp;
  };
  std::vector<Draw> draws(static_cast<size_t>(slice.rows(n)));
  auto factor = [&](float b) { return float(gen.uniform(std::max(0.0, 1.0 - b), 1.0 + b)); };
  for (auto& d : draws) {
    d.order = {0, 1, 2, 3};
    for (int i = 3; i > 0; --i) std::swap(d.order[i], d.order[gen.uniform_int(uint64_t(i + 1))]);  // Fisher-Yates
    d.fb = o.brightness > 0 ? factor(o.brightness) : 1.f;
    d.fc = o.contrast > 0 ? factor(o.contrast) : 1.f;
    d.fs = o.saturation > 0 ? factor(o.saturation) : 1.f;
    d.fh = o.hue > 0 ? float(gen.uniform(-o.hue, o.hue)) : 0.f;
    d.fsharp = o.sharpness > 0 ? factor(o.sharpness) : 1.f;
  }
  Tensor out = images.clone();
  float* base = out.data();
#pragma omp parallel for schedule(dynamic) num_threads(num_threads())
  for (int64_t i = 0; i < n; ++i) {
    float* p = base + i * 3 * hw;
    const Draw& d = draws[static_cast<size_t>(draws.size() == size_t(n) ? i : slice.first + i)];
    for (int op : d.order) {
      if (op == 0 && o.brightness > 0) brightness1(p, p, hw, d.fb);
      if (op == 1 && o.contrast > 0) contrast1(p, p, hw, d.fc);
      if (op == 2 && o.saturation > 0) saturation1(p, p, hw, d.fs);
      if (op == 3 && o.hue > 0) hue1(p, p, hw, d.fh);
    }
    if (o.sharpness > 0 && h > 2 && w > 2) sharpness1(p, p, h, w, d.fsharp);
  }
  return out;
}

}  // namespace ipress::vision
