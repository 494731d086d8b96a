// Shape validation for the convolution kernels.
#include <string>

#include "check.h"
#include "ipress/kernels/conv.h"

namespace ipress::kernels {
namespace {
std::string s2(int64_t a, int64_t b) { return std::to_string(a) + "x" + std::to_string(b); }
}  // namespace

void check_shape(const Conv2dShape& s, const char* op) {
  const bool ok = s.n > 0 && s.c_in > 0 && s.h > 0 && s.w > 0 && s.c_out > 0 && s.kh > 0 &&
                  s.kw > 0 && s.stride_h > 0 && s.stride_w > 0 && s.pad_h >= 0 && s.pad_w >= 0 &&
                  s.dil_h > 0 && s.dil_w > 0;
  if (!ok || s.out_h() <= 0 || s.out_w() <= 0)
    throw Error(std::string(op) + ": invalid shape x (" + std::to_string(s.n) + "," +
                std::to_string(s.c_in) + "," + s2(s.h, s.w) + "), weight (" +
                std::to_string(s.c_out) + "," + std::to_string(s.c_in) + "," + s2(s.kh, s.kw) +
                "), stride " + s2(s.stride_h, s.stride_w) + ", pad " + s2(s.pad_h, s.pad_w) +
                ", dilation " + s2(s.dil_h, s.dil_w) + " (empty or negative output?)");
}

void check_shape(const Conv1dShape& s, const char* op) {
  const bool ok = s.n > 0 && s.c_in > 0 && s.l > 0 && s.c_out > 0 && s.k > 0 && s.stride > 0 &&
                  s.pad >= 0 && s.dil > 0;
  if (!ok || s.out_l() <= 0)
    throw Error(std::string(op) + ": invalid shape x (" + std::to_string(s.n) + "," +
                std::to_string(s.c_in) + "," + std::to_string(s.l) + "), weight (" +
                std::to_string(s.c_out) + "," + std::to_string(s.c_in) + "," +
                std::to_string(s.k) + "), stride " + std::to_string(s.stride) + ", pad " +
                std::to_string(s.pad) + ", dilation " + std::to_string(s.dil));
}

void check_shape(const ConvTranspose1dShape& s, const char* op) {
  const bool ok = s.n > 0 && s.c_in > 0 && s.l > 0 && s.c_out > 0 && s.k > 0 && s.stride > 0 &&
                  s.pad >= 0 && s.dil > 0 && s.output_pad >= 0 &&
                  (s.output_pad < s.stride || s.output_pad < s.dil);
  if (!ok || s.out_l() <= 0)
    throw Error(std::string(op) + ": invalid shape x (" + std::to_string(s.n) + "," +
                std::to_string(s.c_in) + "," + std::to_string(s.l) + "), weight (" +
                std::to_string(s.c_in) + "," + std::to_string(s.c_out) + "," +
                std::to_string(s.k) + "), stride " + std::to_string(s.stride) + ", pad " +
                std::to_string(s.pad) + ", output_padding " + std::to_string(s.output_pad) +
                ", dilation " + std::to_string(s.dil));
}

}  // namespace ipress::kernels
