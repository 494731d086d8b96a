#pragma once
// im2col / col2im for one image (private to libipress/src/kernels).
// Geometry: input (C,H,W), kernel KHxKW, output OHxOW. The column matrix has C*KH*KW rows
// ((c*KH + i)*KW + j) and OH*OW columns (oh*OW + ow), row r starting at col + r*ld.
#include <cstdint>

#include "ipress/kernels/conv.h"

namespace ipress::kernels::detail {

struct ColGeom {
  int64_t c, h, w, kh, kw, sh, sw, ph, pw, dh, dw, oh, ow;
  int64_t rows() const { return c * kh * kw; }
  int64_t cols() const { return oh * ow; }
  bool identity() const {  // 1x1, stride 1, no padding: the column matrix IS the image
    return kh == 1 && kw == 1 && sh == 1 && sw == 1 && ph == 0 && pw == 0 && oh == h && ow == w;
  }
};

/// The column geometry of a 2-D convolution.
inline ColGeom geom(const Conv2dShape& s) {
  return {s.c_in,  s.h,     s.w,     s.kh,    s.kw,      s.stride_h, s.stride_w,
          s.pad_h, s.pad_w, s.dil_h, s.dil_w, s.out_h(), s.out_w()};
}

/// A 1-D convolution as a 2-D one of height 1.
inline Conv2dShape as_2d(const Conv1dShape& s) {
  Conv2dShape t{s.n, s.c_in, 1, s.l, s.c_out, 1, s.k};
  t.stride_w = s.stride;
  t.pad_w = s.pad;
  t.dil_w = s.dil;
  return t;
}

/// d[o] = s[o * stride] for o < n (AVX-512 permutes for stride 2); reads s[0 .. (n-1)*stride].
void copy_strided(float* d, const float* s, int64_t n, int64_t stride);

/// True for the geometries im2col_1d fills: 1-D (height 1), stride 1, any padding and dilation.
inline bool im2col_1d_applies(const ColGeom& g) {
  return g.h == 1 && g.kh == 1 && g.oh == 1 && g.sw == 1;
}
/// The column matrix of nb images for channels [c0, c1): image b is x + b * in_size, and its
/// columns start at col + b * ow in each row (row stride ld >= nb * ow). The same values as
/// im2col image by image; for 1-D geometries (im2col_1d_applies), whose rows are a few floats
/// per image (the U-Net's 4-16 positions), as masked 16-float loads and stores.
void im2col_1d(const ColGeom& g, const float* x, int64_t in_size, int64_t nb, float* col,
               int64_t ld, int64_t c0, int64_t c1);

/// Fills the column matrix for channels [c0, c1) of x (C,H,W) and output columns [p0, p1)
/// (column p goes to col[row*ld + p - p0]).
void im2col(const ColGeom& g, const float* x, float* col, int64_t ld, int64_t c0, int64_t c1,
            int64_t p0, int64_t p1);
/// Adds the column matrix (columns [p0, p1)) back into channels [c0, c1) of x (C,H,W).
void col2im_add(const ColGeom& g, const float* col, int64_t ld, float* x, int64_t c0, int64_t c1,
                int64_t p0, int64_t p1);

inline void im2col(const ColGeom& g, const float* x, float* col, int64_t ld, int64_t c0,
                   int64_t c1) {
  im2col(g, x, col, ld, c0, c1, 0, g.cols());
}
inline void col2im_add(const ColGeom& g, const float* col, int64_t ld, float* x, int64_t c0,
                       int64_t c1) {
  col2im_add(g, col, ld, x, c0, c1, 0, g.cols());
}

}  // namespace ipress::kernels::detail
