#include "ipress/audio/resample.h"

#include <soxr.h>

#include <cmath>
#include <string>
#include <utility>

#include "ipress/base/error.h"

namespace ipress::audio {
namespace {

soxr_t as_soxr(void* p) { return static_cast<soxr_t>(p); }

void check_rates(double in_hz, double out_hz) {
  if (!std::isfinite(in_hz) || !std::isfinite(out_hz) || in_hz <= 0 || out_hz <= 0) {
    throw Error("resample: sample rates must be finite and > 0 (got " + std::to_string(in_hz) +
                " Hz -> " + std::to_string(out_hz) + " Hz)");
  }
}

}  // namespace

Resampler::Resampler(double in_hz, double out_hz) : in_hz_(in_hz), out_hz_(out_hz) {
  check_rates(in_hz, out_hz);
  if (in_hz == out_hz) return;
  // Linear phase (the default of the HQ recipe) keeps every frequency's delay equal, so soxr can
  // remove it exactly; one thread keeps the arithmetic order fixed.
  const soxr_io_spec_t io = soxr_io_spec(SOXR_FLOAT32_I, SOXR_FLOAT32_I);
  const soxr_quality_spec_t quality = soxr_quality_spec(SOXR_HQ, 0);
  const soxr_runtime_spec_t runtime = soxr_runtime_spec(1);
  soxr_error_t err = nullptr;
  soxr_ = soxr_create(in_hz, out_hz, 1, &err, &io, &quality, &runtime);
  if (err != nullptr || soxr_ == nullptr) {
    throw Error("resample: soxr_create(" + std::to_string(in_hz) + " -> " + std::to_string(out_hz) +
                " Hz) failed: " + (err ? err : "unknown error"));
  }
}

Resampler::~Resampler() {
  if (soxr_ != nullptr) soxr_delete(as_soxr(soxr_));
}

Resampler::Resampler(Resampler&& other) noexcept
    : in_hz_(other.in_hz_), out_hz_(other.out_hz_), soxr_(std::exchange(other.soxr_, nullptr)),
      flushed_(other.flushed_), samples_in_(other.samples_in_), samples_out_(other.samples_out_) {}

Resampler& Resampler::operator=(Resampler&& other) noexcept {
  if (this != &other) {
    if (soxr_ != nullptr) soxr_delete(as_soxr(soxr_));
    in_hz_ = other.in_hz_;
    out_hz_ = other.out_hz_;
    soxr_ = std::exchange(other.soxr_, nullptr);
    flushed_ = other.flushed_;
    samples_in_ = other.samples_in_;
    samples_out_ = other.samples_out_;
  }
  return *this;
}

// Runs soxr until it has consumed all n inputs (in != null) or, at end of input (in == null),
// until it produces nothing more. The output buffer grows in chunks, so any block size works.
void Resampler::drain(const float* in, size_t n, std::vector<float>& out) {
  const double ratio = out_hz_ / in_hz_;
  size_t consumed = 0;
  for (;;) {
    const size_t remaining = n - consumed;
    const size_t chunk = static_cast<size_t>(std::ceil(static_cast<double>(remaining) * ratio)) + 1024;
    const size_t old_size = out.size();
    out.resize(old_size + chunk);
    size_t idone = 0, odone = 0;
    const soxr_error_t err =
        soxr_process(as_soxr(soxr_), in ? in + consumed : nullptr, in ? remaining : 0, &idone,
                     out.data() + old_size, chunk, &odone);
    out.resize(old_size + odone);
    if (err != nullptr) throw Error(std::string("resample: soxr_process failed: ") + err);
    consumed += idone;
    samples_out_ += static_cast<int64_t>(odone);
    if (in != nullptr) {
      if (consumed >= n && odone < chunk) break;
    } else if (odone == 0) {
      break;
    }
  }
}

void Resampler::process(const float* in, size_t n, std::vector<float>& out) {
  if (flushed_) throw Error("Resampler::process: the stream was flushed; call reset() to start a new one");
  if (n == 0) return;
  if (in == nullptr) throw Error("Resampler::process: null input with n = " + std::to_string(n));
  samples_in_ += static_cast<int64_t>(n);
  if (soxr_ == nullptr) {
    out.insert(out.end(), in, in + n);
    samples_out_ += static_cast<int64_t>(n);
    return;
  }
  drain(in, n, out);
}

std::vector<float> Resampler::process(const std::vector<float>& in) {
  std::vector<float> out;
  process(in.data(), in.size(), out);
  return out;
}

void Resampler::flush(std::vector<float>& out) {
  if (flushed_) throw Error("Resampler::flush: the stream was already flushed; call reset() first");
  flushed_ = true;
  if (soxr_ == nullptr) return;
  drain(nullptr, 0, out);
}

void Resampler::reset() {
  if (soxr_ != nullptr) {
    const soxr_error_t err = soxr_clear(as_soxr(soxr_));
    if (err != nullptr) throw Error(std::string("Resampler::reset: soxr_clear failed: ") + err);
  }
  flushed_ = false;
  samples_in_ = samples_out_ = 0;
}

double Resampler::delay() const { return soxr_ == nullptr ? 0.0 : soxr_delay(as_soxr(soxr_)); }

std::vector<float> resample(const std::vector<float>& in, double in_hz, double out_hz) {
  Resampler r(in_hz, out_hz);
  std::vector<float> out;
  out.reserve(static_cast<size_t>(std::ceil(static_cast<double>(in.size()) * out_hz / in_hz)) + 16);
  r.process(in.data(), in.size(), out);
  r.flush(out);
  return out;
}

}  // namespace ipress::audio
