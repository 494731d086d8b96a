#include "ipress/nn/unet1d.h"

#include <cmath>
#include <string>

#include <nlohmann/json.hpp>

#include "ipress/base/error.h"
#include "ipress/core/autograd.h"
#include "ipress/core/ops.h"
#include "ipress/kernels/gemm.h"
#include "ipress/nn/activation.h"

namespace ipress::nn {
namespace {

// Downsample1d / Upsample1d of DP: a module whose only child is "conv".
class Resample1d : public UnaryModule {
 public:
  Resample1d(int64_t c, bool up, Generator& gen) : up_(up) {
    if (up)
      conv_ = register_module("conv", std::make_shared<ConvTranspose1d>(ConvTranspose1dOptions{c, c, 4, 2, 1}, gen));
    else
      conv_ = register_module("conv", std::make_shared<Conv1d>(Conv1dOptions{c, c, 3, 2, 1}, gen));
  }
  std::string type_name() const override { return up_ ? "Upsample1d" : "Downsample1d"; }
  Tensor forward(const Tensor& x) override { return conv_->forward(x); }

 private:
  bool up_;
  std::shared_ptr<UnaryModule> conv_;
};

}  // namespace

SinusoidalPosEmb::SinusoidalPosEmb(int64_t dim) : dim_(dim) {
  if (dim < 4 || dim % 2 != 0) throw Error("SinusoidalPosEmb: dim must be even and >= 4, got " + std::to_string(dim));
}

Tensor SinusoidalPosEmb::forward(const Tensor& x) {
  if (x.ndim() != 1) throw Error("SinusoidalPosEmb: expected timesteps (B), got " + shape_str(x));
  const int64_t half = dim_ / 2, b = x.dim(0);
  Tensor out = empty({b, dim_});
  const double scale = std::log(10000.0) / double(half - 1);
  for (int64_t r = 0; r < b; ++r) {
    for (int64_t i = 0; i < half; ++i) {
      // float32 frequency, as torch.exp(arange * -scale) computes it
      const float f = std::exp(float(i) * -float(scale));
      const float a = x.data()[r] * f;
      out.data()[r * dim_ + i] = std::sin(a);
      out.data()[r * dim_ + half + i] = std::cos(a);
    }
  }
  return out;  // a constant of the timesteps: no gradient flows to them (they are integers in DP)
}

Conv1dBlock::Conv1dBlock(int64_t in, int64_t out, int64_t kernel, int64_t groups, Generator& gen) {
  auto seq = std::make_shared<Sequential>();
  seq->push_back(std::make_shared<Conv1d>(Conv1dOptions{in, out, kernel, 1, kernel / 2}, gen));
  seq->push_back(std::make_shared<GroupNorm>(groups, out));
  seq->push_back(std::make_shared<Mish>());
  block_ = register_module("block", seq);
}

ConditionalResidualBlock1D::ConditionalResidualBlock1D(int64_t in, int64_t out, int64_t cond_dim, int64_t kernel,
                                                       int64_t groups, bool cond_predict_scale, Generator& gen)
    : out_(out), scale_(cond_predict_scale) {
  auto blocks = register_module("blocks", std::make_shared<ModuleList>());
  block0_ = blocks->push_back(std::make_shared<Conv1dBlock>(in, out, kernel, groups, gen));
  block1_ = blocks->push_back(std::make_shared<Conv1dBlock>(out, out, kernel, groups, gen));
  auto enc = register_module("cond_encoder", std::make_shared<Sequential>());
  enc->push_back(std::make_shared<Mish>());
  cond_linear_ = enc->push_back(std::make_shared<Linear>(cond_dim, scale_ ? 2 * out : out, gen));
  if (in != out) residual_ = register_module("residual_conv", std::make_shared<Conv1d>(Conv1dOptions{in, out, 1}, gen));
}

Tensor ConditionalResidualBlock1D::forward(const Tensor& x, const Tensor& cond) {
  return forward_film(x, cond_linear_->forward(mish(cond)));  // e (B, 2 out) or (B, out)
}

ConditionalResidualBlock1D::FilmSplit ConditionalResidualBlock1D::split_film(const Tensor& mish_global,
                                                                            int64_t step_dim) const {
  const Tensor& w = cond_linear_->weight;  // (rows, step_dim + global_dim)
  const int64_t global_dim = w.dim(1) - step_dim;
  if (step_dim <= 0 || global_dim <= 0 || mish_global.ndim() != 2 || mish_global.dim(1) != global_dim)
    throw Error("ConditionalResidualBlock1D: cannot split cond_encoder weight " + shape_str(w) + " at " +
                std::to_string(step_dim) + " for global condition " + shape_str(mish_global));
  FilmSplit split;
  split.step_weight = narrow(w, 1, 0, step_dim);
  const Tensor& bias = cond_linear_->bias;
  if (grad_enabled() || !bias.defined()) {
    split.global_term = linear(mish_global, narrow(w, 1, step_dim, global_dim), bias);
    return split;
  }
  // Without autograd the global half is read in place (row stride step_dim + global_dim): the
  // product linear() runs on narrow's copy, without copying the bulk of the weight (95 MB per
  // act for the paper U-Net).
  const int64_t rows = mish_global.dim(0), outf = w.dim(0);
  split.global_term = empty({rows, outf});
  kernels::gemm_bias(false, true, rows, outf, global_dim, 1.f, mish_global.data(), global_dim,
                     w.data() + step_dim, w.dim(1), bias.data(), split.global_term.data(), outf);
  return split;
}

Tensor ConditionalResidualBlock1D::forward_split(const Tensor& x, const Tensor& mish_step, const FilmSplit& split) {
  return forward_film(x, add(linear(mish_step, split.step_weight, Tensor()), split.global_term));
}

Tensor ConditionalResidualBlock1D::forward_film(const Tensor& x, const Tensor& e) {
  Tensor h = block0_->forward(x);
  const int64_t b = e.dim(0);
  if (scale_) {
    Tensor scale = reshape(narrow(e, 1, 0, out_), {b, out_, 1});
    Tensor bias = reshape(narrow(e, 1, out_, out_), {b, out_, 1});
    h = add(mul(scale, h), bias);
  } else {
    h = add(h, reshape(e, {b, out_, 1}));
  }
  h = block1_->forward(h);
  return add(h, residual_ ? residual_->forward(x) : x);
}

ConditionalUnet1D::ConditionalUnet1D(const Unet1dOptions& o, Generator& gen) : options_(o) {
  if (o.input_dim <= 0 || o.global_cond_dim < 0 || o.down_dims.empty() || o.kernel_size <= 0 || o.n_groups <= 0)
    throw Error("ConditionalUnet1D: input_dim and kernel_size must be positive, global_cond_dim >= 0, down_dims non-empty");
  for (int64_t d : o.down_dims)
    if (d <= 0 || d % o.n_groups != 0 || o.down_dims[0] % 8 != 0)
      throw Error("ConditionalUnet1D: down_dims must be positive multiples of n_groups " + std::to_string(o.n_groups) +
                  " (and down_dims[0] of 8, the final block's groups)");
  const int64_t d = o.diffusion_step_embed_dim, cond_dim = d + o.global_cond_dim, k = o.kernel_size, g = o.n_groups;
  std::vector<int64_t> dims = {o.input_dim};
  dims.insert(dims.end(), o.down_dims.begin(), o.down_dims.end());
  const size_t levels = o.down_dims.size();
  const int64_t mid = o.down_dims.back();

  // Registration order as DP's __init__: mid, step encoder, up, down, final.
  auto mids = register_module("mid_modules", std::make_shared<ModuleList>());
  for (int i = 0; i < 2; ++i)
    mid_.push_back(mids->push_back(std::make_shared<ConditionalResidualBlock1D>(mid, mid, cond_dim, k, g, o.cond_predict_scale, gen)));

  step_encoder_ = register_module("diffusion_step_encoder", std::make_shared<Sequential>());
  step_encoder_->push_back(std::make_shared<SinusoidalPosEmb>(d));
  step_encoder_->push_back(std::make_shared<Linear>(d, 4 * d, gen));
  step_encoder_->push_back(std::make_shared<Mish>());
  step_encoder_->push_back(std::make_shared<Linear>(4 * d, d, gen));

  auto ups = register_module("up_modules", std::make_shared<ModuleList>());
  for (size_t l = levels - 1; l >= 1; --l) {  // (in, out) = (dims[l], dims[l+1]) reversed over l >= 1
    const int64_t din = dims[l], dout = dims[l + 1];
    auto lvl = ups->push_back(std::make_shared<ModuleList>());
    Level L;
    L.r1 = lvl->push_back(std::make_shared<ConditionalResidualBlock1D>(2 * dout, din, cond_dim, k, g, o.cond_predict_scale, gen));
    L.r2 = lvl->push_back(std::make_shared<ConditionalResidualBlock1D>(din, din, cond_dim, k, g, o.cond_predict_scale, gen));
    L.resample = lvl->push_back(std::make_shared<Resample1d>(din, true, gen));
    up_.push_back(L);
  }

  auto downs = register_module("down_modules", std::make_shared<ModuleList>());
  for (size_t l = 0; l < levels; ++l) {
    const int64_t din = dims[l], dout = dims[l + 1];
    auto lvl = downs->push_back(std::make_shared<ModuleList>());
    Level L;
    L.r1 = lvl->push_back(std::make_shared<ConditionalResidualBlock1D>(din, dout, cond_dim, k, g, o.cond_predict_scale, gen));
    L.r2 = lvl->push_back(std::make_shared<ConditionalResidualBlock1D>(dout, dout, cond_dim, k, g, o.cond_predict_scale, gen));
    if (l + 1 < levels) L.resample = lvl->push_back(std::make_shared<Resample1d>(dout, false, gen));
    down_.push_back(L);
  }

  final_conv_ = register_module("final_conv", std::make_shared<Sequential>());
  final_conv_->push_back(std::make_shared<Conv1dBlock>(dims[1], dims[1], k, 8, gen));
  final_conv_->push_back(std::make_shared<Conv1d>(Conv1dOptions{dims[1], o.input_dim, 1}, gen));
}

void ConditionalUnet1D::check_sample(const Tensor& sample, const Tensor& timesteps, int64_t batch) const {
  const auto& o = options_;
  if (sample.ndim() != 3 || sample.dim(2) != o.input_dim || (batch >= 0 && sample.dim(0) != batch))
    throw Error("ConditionalUnet1D: expected sample (" + (batch >= 0 ? std::to_string(batch) : std::string("B")) +
                ",T," + std::to_string(o.input_dim) + "), got " + shape_str(sample));
  const int64_t b = sample.dim(0), t = sample.dim(1);
  const int64_t div = int64_t(1) << (o.down_dims.size() - 1);
  if (t % div != 0)
    throw Error("ConditionalUnet1D: horizon T = " + std::to_string(t) + " must be divisible by " + std::to_string(div));
  if (timesteps.ndim() != 1 || timesteps.dim(0) != b)
    throw Error("ConditionalUnet1D: expected timesteps (" + std::to_string(b) + "), got " + shape_str(timesteps));
}

template <class BlockForward>
Tensor ConditionalUnet1D::run(const Tensor& sample, BlockForward&& block_forward) {
  Tensor x = transpose(sample, 1, 2);
  std::vector<Tensor> skips;
  size_t i = 0;
  for (auto& L : down_) {
    x = block_forward(i + 1, *L.r2, block_forward(i, *L.r1, x));
    i += 2;
    skips.push_back(x);
    if (L.resample) x = L.resample->forward(x);
  }
  for (auto& m : mid_) x = block_forward(i++, *m, x);
  for (auto& L : up_) {
    x = concat({x, skips.back()}, 1);
    skips.pop_back();
    x = L.resample->forward(block_forward(i + 1, *L.r2, block_forward(i, *L.r1, x)));
    i += 2;
  }
  x = final_conv_->forward(x);
  return transpose(x, 1, 2);
}

Tensor ConditionalUnet1D::forward(const Tensor& sample, const Tensor& timesteps, const Tensor& global_cond) {
  const auto& o = options_;
  check_sample(sample, timesteps, -1);
  const int64_t b = sample.dim(0);
  Tensor cond = step_encoder_->forward(timesteps);
  if (o.global_cond_dim > 0) {
    if (!global_cond.defined() || global_cond.ndim() != 2 || global_cond.dim(0) != b ||
        global_cond.dim(1) != o.global_cond_dim)
      throw Error("ConditionalUnet1D: expected global_cond (" + std::to_string(b) + "," +
                  std::to_string(o.global_cond_dim) + "), got " + shape_str(global_cond));
    cond = concat({cond, global_cond}, 1);
  } else if (global_cond.defined()) {
    throw Error("ConditionalUnet1D: global_cond given but global_cond_dim is 0");
  }
  return run(sample, [&](size_t, ConditionalResidualBlock1D& blk, const Tensor& x) { return blk.forward(x, cond); });
}

ConditionalUnet1D::GlobalCondCache ConditionalUnet1D::precompute_global(const Tensor& global_cond) {
  const auto& o = options_;
  if (o.global_cond_dim <= 0) throw Error("ConditionalUnet1D::precompute_global: the model has no global condition");
  if (!global_cond.defined() || global_cond.ndim() != 2 || global_cond.dim(1) != o.global_cond_dim)
    throw Error("ConditionalUnet1D::precompute_global: expected global_cond (B," + std::to_string(o.global_cond_dim) +
                "), got " + shape_str(global_cond));
  NoGradGuard no_grad;
  GlobalCondCache cache;
  cache.batch = global_cond.dim(0);
  const Tensor mg = mish(global_cond);
  auto add_block = [&](const ConditionalResidualBlock1D& blk) {
    cache.blocks.push_back(blk.split_film(mg, o.diffusion_step_embed_dim));
  };
  for (auto& L : down_) { add_block(*L.r1); add_block(*L.r2); }
  for (auto& m : mid_) add_block(*m);
  for (auto& L : up_) { add_block(*L.r1); add_block(*L.r2); }
  return cache;
}

Tensor ConditionalUnet1D::forward(const Tensor& sample, const Tensor& timesteps, const GlobalCondCache& cache) {
  check_sample(sample, timesteps, cache.batch);
  if (cache.blocks.size() != 2 * down_.size() + mid_.size() + 2 * up_.size())
    throw Error("ConditionalUnet1D: global-condition cache made for another model");
  const Tensor ms = mish(step_encoder_->forward(timesteps));
  return run(sample, [&](size_t i, ConditionalResidualBlock1D& blk, const Tensor& x) {
    return blk.forward_split(x, ms, cache.blocks[i]);
  });
}

std::string ConditionalUnet1D::config_json() const {
  nlohmann::json j;
  j["input_dim"] = options_.input_dim;
  j["global_cond_dim"] = options_.global_cond_dim;
  j["diffusion_step_embed_dim"] = options_.diffusion_step_embed_dim;
  j["down_dims"] = options_.down_dims;
  j["kernel_size"] = options_.kernel_size;
  j["n_groups"] = options_.n_groups;
  j["cond_predict_scale"] = options_.cond_predict_scale;
  return j.dump();
}

}  // namespace ipress::nn
