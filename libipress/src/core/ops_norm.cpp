// batch_norm, group_norm, layer_norm around the kernels in kernels/norm.h.
#include <cmath>
#include <memory>

#include "ipress/core/ops.h"
#include "ipress/kernels/norm.h"
#include "ops_util.h"

namespace ipress {

using detail::check_input;

namespace {

void check_affine(const char* op, const Tensor& p, const char* what, const Shape& want,
                  const Shape& xs) {
  if (p.defined() && p.shape() != want) {
    throw Error(std::string(op) + ": " + what + " has shape " + p.shape().str() + ", need " +
                want.str() + " for input " + xs.str());
  }
}

const float* ptr(const Tensor& t) { return t.defined() ? t.data() : nullptr; }

// The tape node shared by the three norms: dx, dgamma, dbeta from a kernel call.
template <class Backward>
void record_norm(const char* op, Tensor& out, const Tensor& x, const Tensor& gamma,
                 const Tensor& beta, Backward bw) {
  const bool nx = x.requires_grad();
  const bool ng = gamma.defined() && gamma.requires_grad();
  const bool nb = beta.defined() && beta.requires_grad();
  const Shape xs = x.shape();
  const Shape ps = gamma.defined() ? gamma.shape() : (beta.defined() ? beta.shape() : Shape{});
  record_op(op, out, {x, gamma, beta}, [=](const Tensor& g) {
    Tensor gx = nx ? empty(xs) : Tensor();
    Tensor gg = ng ? empty(ps) : Tensor();
    Tensor gb = nb ? empty(ps) : Tensor();
    bw(g.data(), nx ? gx.data() : nullptr, ng ? gg.data() : nullptr, nb ? gb.data() : nullptr);
    return std::vector<Tensor>{gx, gg, gb};
  });
}

}  // namespace

Tensor batch_norm(const Tensor& x, const Tensor& gamma, const Tensor& beta, Tensor running_mean,
                  Tensor running_var, bool training, float momentum, float eps) {
  check_input("batch_norm", x);
  if (x.ndim() < 2) throw Error("batch_norm: input " + x.shape().str() + " is not (N,C,...)");
  const int64_t N = x.dim(0), C = x.dim(1), S = x.numel() / (N * C);
  const Shape cs{C};
  check_affine("batch_norm", gamma, "weight", cs, x.shape());
  check_affine("batch_norm", beta, "bias", cs, x.shape());
  check_affine("batch_norm", running_mean, "running_mean", cs, x.shape());
  check_affine("batch_norm", running_var, "running_var", cs, x.shape());
  if (running_mean.defined() != running_var.defined()) {
    throw Error("batch_norm: running_mean and running_var must both be given or both omitted");
  }
  Tensor out = empty(x.shape());
  if (!training) {
    if (!running_mean.defined()) {
      throw Error("batch_norm: eval mode needs running statistics (input " + x.shape().str() + ")");
    }
    kernels::batch_norm_forward_eval(N, C, S, x.data(), ptr(gamma), ptr(beta),
                                     running_mean.data(), running_var.data(), eps, out.data());
    if (needs_grad({&x, &gamma, &beta})) {
      // Eval mode is an affine map per channel: y = (x - rm) * rstd * gamma + beta.
      Tensor xs = x.detach(), gs = gamma.defined() ? gamma.detach() : Tensor();
      auto rstd = std::make_shared<std::vector<float>>(C);
      auto rmean = std::make_shared<std::vector<float>>(running_mean.data(),
                                                        running_mean.data() + C);
      for (int64_t c = 0; c < C; ++c)
        (*rstd)[c] = static_cast<float>(1.0 / std::sqrt(double(running_var.data()[c]) + eps));
      record_norm("batch_norm", out, x, gamma, beta,
                  [=](const float* dy, float* dx, float* dgamma, float* dbeta) {
                    const float* px = xs.data();
                    for (int64_t c = 0; c < C; ++c) {
                      const float sc = (*rstd)[c] * (gs.defined() ? gs.data()[c] : 1.f);
                      double sg = 0, sb = 0;
                      for (int64_t n = 0; n < N; ++n) {
                        const int64_t o = (n * C + c) * S;
                        for (int64_t i = 0; i < S; ++i) {
                          if (dx) dx[o + i] = dy[o + i] * sc;
                          sg += double(dy[o + i]) * (px[o + i] - (*rmean)[c]) * (*rstd)[c];
                          sb += dy[o + i];
                        }
                      }
                      if (dgamma) dgamma[c] = static_cast<float>(sg);
                      if (dbeta) dbeta[c] = static_cast<float>(sb);
                    }
                  });
    }
    return out;
  }
  const int64_t M = N * S;
  if (M < 2) {
    throw Error("batch_norm: training needs more than 1 value per channel (input " +
                x.shape().str() + ")");
  }
  Tensor mean = empty(cs), rstd = empty(cs);
  kernels::batch_norm_forward_train(N, C, S, x.data(), ptr(gamma), ptr(beta), eps, out.data(),
                                    mean.data(), rstd.data());
  if (running_mean.defined()) {
    float* rm = running_mean.data();
    float* rv = running_var.data();
    for (int64_t c = 0; c < C; ++c) {
      const double r = rstd.data()[c];
      const double var = 1.0 / (r * r) - eps;  // biased batch variance
      const double unbiased = var * double(M) / double(M - 1);
      rm[c] = static_cast<float>((1.0 - momentum) * rm[c] + momentum * mean.data()[c]);
      rv[c] = static_cast<float>((1.0 - momentum) * rv[c] + momentum * unbiased);
    }
  }
  if (needs_grad({&x, &gamma, &beta})) {
    Tensor xs = x.detach(), gs = gamma.defined() ? gamma.detach() : Tensor();
    record_norm("batch_norm", out, x, gamma, beta,
                [=](const float* dy, float* dx, float* dgamma, float* dbeta) {
                  kernels::batch_norm_backward(N, C, S, xs.data(), ptr(gs), mean.data(),
                                               rstd.data(), dy, dx, dgamma, dbeta);
                });
  }
  return out;
}

Tensor group_norm(const Tensor& x, int64_t groups, const Tensor& gamma, const Tensor& beta,
                  float eps) {
  check_input("group_norm", x);
  if (x.ndim() < 2) throw Error("group_norm: input " + x.shape().str() + " is not (N,C,...)");
  const int64_t N = x.dim(0), C = x.dim(1), S = x.numel() / (N * C);
  if (groups <= 0 || C % groups != 0) {
    throw Error("group_norm: " + std::to_string(groups) + " groups do not divide the " +
                std::to_string(C) + " channels of input " + x.shape().str());
  }
  const Shape cs{C};
  check_affine("group_norm", gamma, "weight", cs, x.shape());
  check_affine("group_norm", beta, "bias", cs, x.shape());
  Tensor out = empty(x.shape());
  Tensor mean = empty(Shape{N * groups}), rstd = empty(Shape{N * groups});
  kernels::group_norm_forward(N, C, S, groups, x.data(), ptr(gamma), ptr(beta), eps, out.data(),
                              mean.data(), rstd.data());
  if (needs_grad({&x, &gamma, &beta})) {
    Tensor xs = x.detach(), gs = gamma.defined() ? gamma.detach() : Tensor();
    record_norm("group_norm", out, x, gamma, beta,
                [=](const float* dy, float* dx, float* dgamma, float* dbeta) {
                  kernels::group_norm_backward(N, C, S, groups, xs.data(), ptr(gs), mean.data(),
                                               rstd.data(), dy, dx, dgamma, dbeta);
                });
  }
  return out;
}

Tensor layer_norm(const Tensor& x, const Shape& normalized_shape, const Tensor& gamma,
                  const Tensor& beta, float eps) {
  check_input("layer_norm", x);
  const Shape& s = x.shape();
  const int64_t k = normalized_shape.size();
  bool ok = k >= 1 && k <= s.size();
  for (int64_t i = 0; ok && i < k; ++i) ok = s[s.size() - k + i] == normalized_shape[i];
  if (!ok) {
    throw Error("layer_norm: normalized shape " + normalized_shape.str() +
                " is not the trailing shape of input " + s.str());
  }
  check_affine("layer_norm", gamma, "weight", normalized_shape, s);
  check_affine("layer_norm", beta, "bias", normalized_shape, s);
  const int64_t D = normalized_shape.numel(), R = x.numel() / D;
  Tensor out = empty(s);
  Tensor mean = empty(Shape{R}), rstd = empty(Shape{R});
  kernels::layer_norm_forward(R, D, x.data(), ptr(gamma), ptr(beta), eps, out.data(),
                              mean.data(), rstd.data());
  if (needs_grad({&x, &gamma, &beta})) {
    Tensor xs = x.detach(), gs = gamma.defined() ? gamma.detach() : Tensor();
    record_norm("layer_norm", out, x, gamma, beta,
                [=](const float* dy, float* dx, float* dgamma, float* dbeta) {
                  kernels::layer_norm_backward(R, D, xs.data(), ptr(gs), mean.data(), rstd.data(),
                                               dy, dx, dgamma, dbeta);
                });
  }
  return out;
}

}  // namespace ipress
