// softmax / log_softmax over any dim, dropout, fused attention and spatial softmax.
#include <cmath>

#include "ipress/base/rng.h"
#include "ipress/core/ops.h"
#include "ipress/kernels/attention.h"
#include "ipress/kernels/softmax.h"
#include "ops_util.h"

namespace ipress {

using detail::check_input;

namespace {

// Softmax-like op over the last dim with forward/backward kernels taking the output.
template <class Fwd, class Bwd>
Tensor last_dim_op(const char* op, const Tensor& x, Fwd fwd, Bwd bwd) {
  const int64_t D = x.dim(-1), R = x.numel() / D;
  Tensor out = empty(x.shape());
  fwd(R, D, x.data(), out.data());
  if (needs_grad({&x})) {
    Tensor ys = out.detach();
    record_op(op, out, {x}, [ys, R, D, bwd](const Tensor& g) {
      Tensor dx = empty(ys.shape());
      bwd(R, D, ys.data(), g.data(), dx.data());
      return std::vector<Tensor>{dx};
    });
  }
  return out;
}

template <class Fwd, class Bwd>
Tensor any_dim_op(const char* op, const Tensor& x, int64_t dim, Fwd fwd, Bwd bwd) {
  check_input(op, x);
  if (x.ndim() == 0) return last_dim_op(op, reshape(x, Shape{1}), fwd, bwd);
  const int64_t d = detail::normalize_dim(op, dim, x.shape());
  const int64_t last = x.ndim() - 1;
  if (d == last) return last_dim_op(op, x, fwd, bwd);
  // Move dim to the end, apply, move it back (both permutes are on the tape).
  return transpose(last_dim_op(op, transpose(x, d, last), fwd, bwd), d, last);
}

}  // namespace

Tensor softmax(const Tensor& x, int64_t dim) {
  return any_dim_op("softmax", x, dim, kernels::softmax_forward, kernels::softmax_backward);
}

Tensor log_softmax(const Tensor& x, int64_t dim) {
  return any_dim_op("log_softmax", x, dim, kernels::log_softmax_forward,
                    kernels::log_softmax_backward);
}

Tensor dropout(const Tensor& x, float p, bool training, Generator& gen) {
  check_input("dropout", x);
  if (!(p >= 0.f && p < 1.f)) {
    throw Error("dropout: probability " + std::to_string(p) + " outside [0, 1)");
  }
  if (!training || p == 0.f) return x;
  const float scale = 1.f / (1.f - p);
  Tensor mask = empty(x.shape());
  float* pm = mask.data();
  for (int64_t i = 0; i < x.numel(); ++i) pm[i] = gen.bernoulli(p) ? 0.f : scale;
  Tensor out = empty(x.shape());
  const float* px = x.data();
  float* po = out.data();
  for (int64_t i = 0; i < x.numel(); ++i) po[i] = px[i] * pm[i];
  if (needs_grad({&x})) {
    record_op("dropout", out, {x}, [mask](const Tensor& g) {
      NoGradGuard no_grad;
      return std::vector<Tensor>{mul(g, mask)};
    });
  }
  return out;
}

namespace {

// The fused attention's forward and tape node, for both layouts: BH slices placed as layout
// says, out of shape out_shape; scale <= 0 means 1/sqrt(D).
Tensor attention_node(const char* op, const Tensor& q, const Tensor& k, const Tensor& v,
                      int64_t BH, int64_t Lq, int64_t Lk, int64_t D, int64_t Dv, float scale,
                      const Shape& out_shape, const kernels::SdpaLayout& layout) {
  const float sc = scale > 0.f ? scale : 1.f / std::sqrt(static_cast<float>(D));
  Tensor out = empty(out_shape);
  const bool grad = needs_grad({&q, &k, &v});
  Tensor lse = grad ? empty(Shape{BH, Lq}) : Tensor();
  kernels::sdpa_forward(BH, Lq, Lk, D, Dv, sc, q.data(), k.data(), v.data(), out.data(),
                        grad ? lse.data() : nullptr, layout);
  if (grad) {
    const bool nq = q.requires_grad(), nk = k.requires_grad(), nv = v.requires_grad();
    Tensor qs = q.detach(), ks = k.detach(), vs = v.detach(), os = out.detach();
    record_op(op, out, {q, k, v}, [=](const Tensor& g) {
      Tensor dq = nq ? empty(qs.shape()) : Tensor();
      Tensor dk = nk ? empty(ks.shape()) : Tensor();
      Tensor dv = nv ? empty(vs.shape()) : Tensor();
      kernels::sdpa_backward(BH, Lq, Lk, D, Dv, sc, qs.data(), ks.data(), vs.data(), os.data(),
                             lse.data(), g.data(), nq ? dq.data() : nullptr,
                             nk ? dk.data() : nullptr, nv ? dv.data() : nullptr, layout);
      return std::vector<Tensor>{dq, dk, dv};
    });
  }
  return out;
}

}  // namespace

Tensor scaled_dot_product_attention(const Tensor& q, const Tensor& k, const Tensor& v,
                                    float scale) {
  const char* op = "scaled_dot_product_attention";
  check_input(op, q, "q");
  check_input(op, k, "k");
  check_input(op, v, "v");
  const Shape &sq = q.shape(), &sk = k.shape(), &sv = v.shape();
  bool ok = sq.size() >= 2 && sq.size() == sk.size() && sq.size() == sv.size() &&
            sq.back() == sk.back() && sk[sk.size() - 2] == sv[sv.size() - 2];
  for (int64_t i = 0; ok && i + 2 < sq.size(); ++i) ok = sq[i] == sk[i] && sq[i] == sv[i];
  if (!ok) {
    throw Error(std::string(op) + ": q " + sq.str() + ", k " + sk.str() + ", v " + sv.str() +
                " do not fit (need (...,Lq,D), (...,Lk,D), (...,Lk,Dv))");
  }
  const int64_t nd = sq.size();
  const int64_t Lq = sq[nd - 2], D = sq[nd - 1], Lk = sk[nd - 2], Dv = sv[nd - 1];
  Shape so = sq;
  so[nd - 1] = Dv;
  return attention_node(op, q, k, v, q.numel() / (Lq * D), Lq, Lk, D, Dv, scale, so, {});
}

Tensor scaled_dot_product_attention_heads(const Tensor& q, const Tensor& k, const Tensor& v,
                                          int64_t num_heads, float scale) {
  const char* op = "scaled_dot_product_attention_heads";
  check_input(op, q, "q");
  check_input(op, k, "k");
  check_input(op, v, "v");
  const int64_t H = num_heads;
  const bool ok = H > 0 && q.ndim() == 3 && k.ndim() == 3 && v.ndim() == 3 &&
                  q.dim(0) == k.dim(0) && q.dim(0) == v.dim(0) && k.dim(1) == v.dim(1) &&
                  q.dim(2) == k.dim(2) && q.dim(2) % H == 0 && v.dim(2) % H == 0;
  if (!ok) {
    throw Error(std::string(op) + ": q " + q.shape().str() + ", k " + k.shape().str() + ", v " +
                v.shape().str() + " do not fit " + std::to_string(num_heads) +
                " heads (need (B,Lq,H*D), (B,Lk,H*D), (B,Lk,H*Dv))");
  }
  const int64_t B = q.dim(0), Lq = q.dim(1), Lk = k.dim(1), D = q.dim(2) / H, Dv = v.dim(2) / H;
  return attention_node(op, q, k, v, B * H, Lq, Lk, D, Dv, scale, Shape{B, Lq, H * Dv},
                        kernels::SdpaLayout{H, H * D, H * D, H * Dv, H * Dv});
}

Tensor spatial_softmax(const Tensor& features) {
  check_input("spatial_softmax", features);
  if (features.ndim() != 4) {
    throw Error("spatial_softmax: input " + features.shape().str() + " is not (N,C,H,W)");
  }
  const int64_t N = features.dim(0), C = features.dim(1), H = features.dim(2),
                W = features.dim(3);
  const int64_t R = N * C, HW = H * W;
  // Keypoint grid: pos_x varies along width, pos_y along height, both linspace(-1, 1).
  auto pos = std::make_shared<std::vector<float>>(2 * HW);
  for (int64_t h = 0; h < H; ++h) {
    for (int64_t w = 0; w < W; ++w) {
      (*pos)[h * W + w] = W > 1 ? -1.f + 2.f * w / (W - 1) : -1.f;
      (*pos)[HW + h * W + w] = H > 1 ? -1.f + 2.f * h / (H - 1) : -1.f;
    }
  }
  Tensor prob = empty(Shape{R, HW});
  kernels::softmax_forward(R, HW, features.data(), prob.data());
  Tensor out = empty(Shape{N, C, 2});
  const float* pp = prob.data();
  float* po = out.data();
  const float* px = pos->data();
  const float* py = pos->data() + HW;
  detail::parallel_for(R, 16, [&](int64_t b, int64_t e) {
    for (int64_t r = b; r < e; ++r) {
      double ex = 0, ey = 0;
      const float* p = pp + r * HW;
      for (int64_t i = 0; i < HW; ++i) {
        ex += double(p[i]) * px[i];
        ey += double(p[i]) * py[i];
      }
      po[2 * r] = static_cast<float>(ex);
      po[2 * r + 1] = static_cast<float>(ey);
    }
  });
  if (needs_grad({&features})) {
    const Shape fs = features.shape();
    Tensor os = out.detach();
    record_op("spatial_softmax", out, {features}, [=](const Tensor& g) {
      // d ex / d logit_i = p_i (px_i - ex); likewise for y.
      Tensor dx = empty(fs);
      const float* pp = prob.data();
      const float* po = os.data();
      const float* pg = g.data();
      const float* px = pos->data();
      const float* py = pos->data() + HW;
      float* pd = dx.data();
      detail::parallel_for(R, 16, [&](int64_t b, int64_t e) {
        for (int64_t r = b; r < e; ++r) {
          const float gx = pg[2 * r], gy = pg[2 * r + 1];
          const float ex = po[2 * r], ey = po[2 * r + 1];
          const float* p = pp + r * HW;
          float* d = pd + r * HW;
          for (int64_t i = 0; i < HW; ++i) d[i] = p[i] * (gx * (px[i] - ex) + gy * (py[i] - ey));
        }
      });
      return std::vector<Tensor>{dx};
    });
  }
  return out;
}

}  // namespace ipress
