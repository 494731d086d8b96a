// Reference convolutions: direct loops over the definition, double accumulation, one thread.
#include <cstddef>
#include <vector>

#include "ipress/kernels/conv.h"
#include "ipress/kernels/naive.h"

namespace ipress::kernels {

void conv2d_forward_naive(const Conv2dShape& s, const float* x, const float* weight,
                          const float* bias, float* y) {
  check_shape(s, "conv2d_forward_naive");
  const int64_t OH = s.out_h(), OW = s.out_w();
  for (int64_t n = 0; n < s.n; ++n)
    for (int64_t co = 0; co < s.c_out; ++co)
      for (int64_t oh = 0; oh < OH; ++oh)
        for (int64_t ow = 0; ow < OW; ++ow) {
          double acc = bias ? bias[co] : 0.0;
          for (int64_t ci = 0; ci < s.c_in; ++ci)
            for (int64_t i = 0; i < s.kh; ++i) {
              const int64_t ih = oh * s.stride_h - s.pad_h + i * s.dil_h;
              if (ih < 0 || ih >= s.h) continue;
              for (int64_t j = 0; j < s.kw; ++j) {
                const int64_t iw = ow * s.stride_w - s.pad_w + j * s.dil_w;
                if (iw < 0 || iw >= s.w) continue;
                acc += static_cast<double>(x[((n * s.c_in + ci) * s.h + ih) * s.w + iw]) *
                       weight[((co * s.c_in + ci) * s.kh + i) * s.kw + j];
              }
            }
          y[((n * s.c_out + co) * OH + oh) * OW + ow] = static_cast<float>(acc);
        }
}

void conv2d_backward_naive(const Conv2dShape& s, const float* x, const float* weight,
                           const float* dy, float* dx, float* dweight, float* dbias) {
  check_shape(s, "conv2d_backward_naive");
  const int64_t OH = s.out_h(), OW = s.out_w();
  std::vector<double> gx(dx ? s.n * s.c_in * s.h * s.w : 0, 0.0);
  std::vector<double> gw(dweight ? s.c_out * s.c_in * s.kh * s.kw : 0, 0.0);
  std::vector<double> gb(dbias ? s.c_out : 0, 0.0);
  for (int64_t n = 0; n < s.n; ++n)
    for (int64_t co = 0; co < s.c_out; ++co)
      for (int64_t oh = 0; oh < OH; ++oh)
        for (int64_t ow = 0; ow < OW; ++ow) {
          const double g = dy[((n * s.c_out + co) * OH + oh) * OW + ow];
          if (dbias) gb[co] += g;
          for (int64_t ci = 0; ci < s.c_in; ++ci)
            for (int64_t i = 0; i < s.kh; ++i) {
              const int64_t ih = oh * s.stride_h - s.pad_h + i * s.dil_h;
              if (ih < 0 || ih >= s.h) continue;
              for (int64_t j = 0; j < s.kw; ++j) {
                const int64_t iw = ow * s.stride_w - s.pad_w + j * s.dil_w;
                if (iw < 0 || iw >= s.w) continue;
                const int64_t xi = ((n * s.c_in + ci) * s.h + ih) * s.w + iw;
                const int64_t wi = ((co * s.c_in + ci) * s.kh + i) * s.kw + j;
                if (dx) gx[xi] += g * weight[wi];
                if (dweight) gw[wi] += g * x[xi];
              }
            }
        }
  for (std::size_t i = 0; i < gx.size(); ++i) dx[i] = static_cast<float>(gx[i]);
  for (std::size_t i = 0; i < gw.size(); ++i) dweight[i] = static_cast<float>(gw[i]);
  for (std::size_t i = 0; i < gb.size(); ++i) dbias[i] = static_cast<float>(gb[i]);
}

void conv1d_forward_naive(const Conv1dShape& s, const float* x, const float* weight,
                          const float* bias, float* y) {
  check_shape(s, "conv1d_forward_naive");
  const int64_t OL = s.out_l();
  for (int64_t n = 0; n < s.n; ++n)
    for (int64_t co = 0; co < s.c_out; ++co)
      for (int64_t o = 0; o < OL; ++o) {
        double acc = bias ? bias[co] : 0.0;
        for (int64_t ci = 0; ci < s.c_in; ++ci)
          for (int64_t j = 0; j < s.k; ++j) {
            const int64_t il = o * s.stride - s.pad + j * s.dil;
            if (il < 0 || il >= s.l) continue;
            acc += static_cast<double>(x[(n * s.c_in + ci) * s.l + il]) *
                   weight[(co * s.c_in + ci) * s.k + j];
          }
        y[(n * s.c_out + co) * OL + o] = static_cast<float>(acc);
      }
}

void conv1d_backward_naive(const Conv1dShape& s, const float* x, const float* weight,
                           const float* dy, float* dx, float* dweight, float* dbias) {
  check_shape(s, "conv1d_backward_naive");
  const int64_t OL = s.out_l();
  std::vector<double> gx(dx ? s.n * s.c_in * s.l : 0, 0.0);
  std::vector<double> gw(dweight ? s.c_out * s.c_in * s.k : 0, 0.0);
  std::vector<double> gb(dbias ? s.c_out : 0, 0.0);
  for (int64_t n = 0; n < s.n; ++n)
    for (int64_t co = 0; co < s.c_out; ++co)
      for (int64_t o = 0; o < OL; ++o) {
        const double g = dy[(n * s.c_out + co) * OL + o];
        if (dbias) gb[co] += g;
        for (int64_t ci = 0; ci < s.c_in; ++ci)
          for (int64_t j = 0; j < s.k; ++j) {
            const int64_t il = o * s.stride - s.pad + j * s.dil;
            if (il < 0 || il >= s.l) continue;
            const int64_t xi = (n * s.c_in + ci) * s.l + il;
            const int64_t wi = (co * s.c_in + ci) * s.k + j;
            if (dx) gx[xi] += g * weight[wi];
            if (dweight) gw[wi] += g * x[xi];
          }
      }
  for (std::size_t i = 0; i < gx.size(); ++i) dx[i] = static_cast<float>(gx[i]);
  for (std::size_t i = 0; i < gw.size(); ++i) dweight[i] = static_cast<float>(gw[i]);
  for (std::size_t i = 0; i < gb.size(); ++i) dbias[i] = static_cast<float>(gb[i]);
}

void conv_transpose1d_forward_naive(const ConvTranspose1dShape& s, const float* x,
                                    const float* weight, const float* bias, float* y) {
  check_shape(s, "conv_transpose1d_forward_naive");
  const int64_t OL = s.out_l();
  std::vector<double> acc(OL);
  for (int64_t n = 0; n < s.n; ++n)
    for (int64_t co = 0; co < s.c_out; ++co) {
      for (int64_t o = 0; o < OL; ++o) acc[o] = bias ? bias[co] : 0.0;
      for (int64_t ci = 0; ci < s.c_in; ++ci)
        for (int64_t il = 0; il < s.l; ++il)
          for (int64_t j = 0; j < s.k; ++j) {
            const int64_t o = il * s.stride - s.pad + j * s.dil;
            if (o < 0 || o >= OL) continue;
            acc[o] += static_cast<double>(x[(n * s.c_in + ci) * s.l + il]) *
                      weight[(ci * s.c_out + co) * s.k + j];
          }
      for (int64_t o = 0; o < OL; ++o) y[(n * s.c_out + co) * OL + o] = static_cast<float>(acc[o]);
    }
}

void conv_transpose1d_backward_naive(const ConvTranspose1dShape& s, const float* x,
                                     const float* weight, const float* dy, float* dx,
                                     float* dweight, float* dbias) {
  check_shape(s, "conv_transpose1d_backward_naive");
  const int64_t OL = s.out_l();
  std::vector<double> gx(dx ? s.n * s.c_in * s.l : 0, 0.0);
  std::vector<double> gw(dweight ? s.c_in * s.c_out * s.k : 0, 0.0);
  std::vector<double> gb(dbias ? s.c_out : 0, 0.0);
  if (dbias)
    for (int64_t n = 0; n < s.n; ++n)
      for (int64_t co = 0; co < s.c_out; ++co)
        for (int64_t o = 0; o < OL; ++o) gb[co] += dy[(n * s.c_out + co) * OL + o];
  for (int64_t n = 0; n < s.n; ++n)
    for (int64_t ci = 0; ci < s.c_in; ++ci)
      for (int64_t il = 0; il < s.l; ++il)
        for (int64_t co = 0; co < s.c_out; ++co)
          for (int64_t j = 0; j < s.k; ++j) {
            const int64_t o = il * s.stride - s.pad + j * s.dil;
            if (o < 0 || o >= OL) continue;
            const double g = dy[(n * s.c_out + co) * OL + o];
            const int64_t xi = (n * s.c_in + ci) * s.l + il;
            const int64_t wi = (ci * s.c_out + co) * s.k + j;
            if (dx) gx[xi] += g * weight[wi];
            if (dweight) gw[wi] += g * x[xi];
          }
  for (std::size_t i = 0; i < gx.size(); ++i) dx[i] = static_cast<float>(gx[i]);
  for (std::size_t i = 0; i < gw.size(); ++i) dweight[i] = static_cast<float>(gw[i]);
  for (std::size_t i = 0; i < gb.size(); ++i) dbias[i] = static_cast<float>(gb[i]);
}

}  // namespace ipress::kernels
