// matmul (2-D, batched, batched @ 2-D) and linear, on kernels::gemm.
#include "ipress/core/ops.h"
#include "ipress/kernels/gemm.h"
#include "ops_util.h"

namespace ipress {

using detail::check_input;

Tensor matmul(const Tensor& a, const Tensor& b) {
  check_input("matmul", a, "first input");
  check_input("matmul", b, "second input");
  const Shape& sa = a.shape();
  const Shape& sb = b.shape();
  auto fail = [&](const char* why) {
    return Error("matmul: shapes " + sa.str() + " and " + sb.str() + " " + why);
  };
  if (sa.size() < 2 || sb.size() < 2) throw fail("need at least 2 dims each");
  const int64_t M = sa[sa.size() - 2], K = sa.back();
  const int64_t K2 = sb[sb.size() - 2], N = sb.back();
  if (K != K2) throw fail("have mismatched inner dims");
  Shape so;
  for (int64_t i = 0; i + 2 < sa.size(); ++i) so.push_back(sa[i]);
  so.push_back(M);
  so.push_back(N);
  const bool b_shared = sb.size() == 2;  // (..., M, K) @ (K, N)
  int64_t batch = 1;
  if (!b_shared) {
    if (sa.size() != sb.size()) throw fail("need equal leading dims (or a 2-D second input)");
    for (int64_t i = 0; i + 2 < sa.size(); ++i) {
      if (sa[i] != sb[i]) throw fail("need equal leading dims (or a 2-D second input)");
      batch *= sa[i];
    }
  } else {
    for (int64_t i = 0; i + 2 < sa.size(); ++i) batch *= sa[i];
  }
  Tensor out = empty(so);
  if (b_shared) {
    kernels::gemm(false, false, batch * M, N, K, 1.f, a.data(), K, b.data(), N, 0.f, out.data(), N);
  } else {
    kernels::gemm_batched(false, false, batch, M, N, K, 1.f, a.data(), K, M * K, b.data(), N,
                          K * N, 0.f, out.data(), N, M * N);
  }
  if (needs_grad({&a, &b})) {
    const bool need_a = a.requires_grad(), need_b = b.requires_grad();
    Tensor as = a.detach(), bs = b.detach();
    record_op("matmul", out, {a, b},
              [as, bs, need_a, need_b, b_shared, batch, M, N, K](const Tensor& g) {
                Tensor ga, gb;
                if (need_a) {  // dA = dC B^T
                  ga = empty(as.shape());
                  if (b_shared) {
                    kernels::gemm(false, true, batch * M, K, N, 1.f, g.data(), N, bs.data(), N,
                                  0.f, ga.data(), K);
                  } else {
                    kernels::gemm_batched(false, true, batch, M, K, N, 1.f, g.data(), N, M * N,
                                          bs.data(), N, K * N, 0.f, ga.data(), K, M * K);
                  }
                }
                if (need_b) {  // dB = A^T dC
                  gb = empty(bs.shape());
                  if (b_shared) {
                    kernels::gemm(true, false, K, N, batch * M, 1.f, as.data(), K, g.data(), N,
                                  0.f, gb.data(), N);
                  } else {
                    kernels::gemm_batched(true, false, batch, K, N, M, 1.f, as.data(), K, M * K,
                                          g.data(), N, M * N, 0.f, gb.data(), N, K * N);
                  }
                }
                return std::vector<Tensor>{ga, gb};
              });
  }
  return out;
}

namespace {

// linear, and linear_leading_rows when full_rows > 0 (x (B, r, in) holding the first r of each
// item's full_rows rows).
Tensor linear_node(const char* op, const Tensor& x, const Tensor& weight, const Tensor& bias, LinearPrecision precision,
                   int64_t full_rows) {
  check_input(op, x);
  check_input(op, weight, "weight");
  const Shape& sx = x.shape();
  const Shape& sw = weight.shape();
  if (sw.size() != 2 || sx.size() < 1 || sx.back() != sw[1]) {
    throw Error(std::string(op) + ": input " + sx.str() + " and weight " + sw.str() +
                " do not fit (need input (..., in) and weight (out, in))");
  }
  const int64_t in = sw[1], outf = sw[0];
  if (bias.defined() && (bias.ndim() != 1 || bias.numel() != outf)) {
    throw Error(std::string(op) + ": bias " + bias.shape().str() + " for weight " + sw.str() +
                " (need (" + std::to_string(outf) + "))");
  }
  if (full_rows > 0 && (sx.size() != 3 || sx[1] > full_rows)) {
    throw Error(std::string(op) + ": input " + sx.str() + " is not (B, r, in) with r <= " + std::to_string(full_rows));
  }
  const int64_t rows = x.numel() / in;
  Shape so = sx;
  so[so.size() - 1] = outf;
  Tensor out = empty(so);
  float* po = out.data();
  const bool f32 = precision == LinearPrecision::kFloat32;
  const auto product = f32 ? kernels::gemm_float32 : kernels::gemm;
  const auto product_bias = f32 ? kernels::gemm_bias_float32 : kernels::gemm_bias;
  if (bias.defined())
    product_bias(false, true, rows, outf, in, 1.f, x.data(), in, weight.data(), in, bias.data(), po, outf);
  else
    product(false, true, rows, outf, in, 1.f, x.data(), in, weight.data(), in, 0.f, po, outf);
  if (needs_grad({&x, &weight, &bias})) {
    const bool need_x = x.requires_grad(), need_w = weight.requires_grad();
    const bool need_b = bias.defined() && bias.requires_grad();
    Tensor xs = x.detach(), ws = weight.detach();
    record_op(op, out, {x, weight, bias},
              [xs, ws, need_x, need_w, need_b, rows, in, outf, product, full_rows, f32](const Tensor& g) {
                Tensor gx, gw, gb;
                if (need_x) {  // dx = dy W
                  gx = empty(xs.shape());
                  product(false, false, rows, in, outf, 1.f, g.data(), outf, ws.data(), in, 0.f,
                          gx.data(), in);
                }
                // dW = dy^T x and db = sum of dy, over the rows as given or laid out among zero rows:
                // the bits of the full layer's sums, whose other rows' gradients are zero
                const bool padded = full_rows > 0 && full_rows > xs.dim(1);
                if (need_w) {
                  gw = empty(ws.shape());
                  if (padded)
                    kernels::gemm_tn_leading_rows(outf, in, xs.dim(0), xs.dim(1), full_rows, 1.f, g.data(), outf,
                                                  xs.data(), in, 0.f, gw.data(), in, f32);
                  else
                    product(true, false, outf, in, rows, 1.f, g.data(), outf, xs.data(), in, 0.f, gw.data(), in);
                }
                // (sum_to adds the rows in order into zero-started doubles, to which zero rows add
                // exact zeros, so the stored rows alone give the same sums)
                if (need_b) gb = detail::sum_to(reshape(g, Shape{rows, outf}), Shape{outf});
                return std::vector<Tensor>{gx, gw, gb};
              });
  }
  return out;
}

}  // namespace

Tensor linear(const Tensor& x, const Tensor& weight, const Tensor& bias, LinearPrecision precision) {
  return linear_node("linear", x, weight, bias, precision, 0);
}

Tensor linear_leading_rows(const Tensor& x, int64_t full_rows, const Tensor& weight, const Tensor& bias,
                           LinearPrecision precision) {
  if (full_rows < 1) throw Error("linear_leading_rows: full_rows " + std::to_string(full_rows) + " < 1");
  return linear_node("linear_leading_rows", x, weight, bias, precision, full_rows);
}

}  // namespace ipress
