#pragma once
// ConditionalUnet1D of Diffusion Policy (diffusion_policy/model/diffusion/conditional_unet1d.py),
// with its parameter names so a DP state_dict loads as is:
//   diffusion_step_encoder = Sequential(SinusoidalPosEmb(d), Linear(d,4d), Mish, Linear(4d,d))
//   cond = concat(step embedding, global_cond)                      (cond_dim = d + global_cond_dim)
//   Conv1dBlock(i,o,k) = block: Conv1d(i,o,k,pad k/2) - GroupNorm(n_groups,o) - Mish
//   ConditionalResidualBlock1D(i,o): h = blocks.0(x); e = cond_encoder.1(Mish(cond));
//     FiLM h = scale * h + bias (e split as (2,o); cond_predict_scale false: h + e with e of size o);
//     h = blocks.1(h); out = h + residual_conv(x) (Conv1d(i,o,1) when i != o, else identity)
//   down_modules.L = [CRB(in,out), CRB(out,out), Downsample1d (Conv1d(c,c,3,2,1)) | Identity (last)]
//   mid_modules = [CRB(D,D), CRB(D,D)]
//   up_modules.L over reversed(in_out[1:]): concat(x, skip) -> CRB(2 out, in) -> CRB(in,in) ->
//     Upsample1d (ConvTranspose1d(c,c,4,2,1)); the level-0 skip is never used (as DP)
//   final_conv = [Conv1dBlock(D0,D0,k) (8 groups), Conv1d(D0, input_dim, 1)]
// forward: sample (B,T,input_dim), timesteps B floats (raw step indices), global_cond
// (B,global_cond_dim) or undefined when global_cond_dim == 0 -> (B,T,input_dim).
// T must be divisible by 2^(len(down_dims)-1). Initialisation is PyTorch's default, from gen.
// FiLM split (inference): every cond_encoder is Linear(Mish(concat(s, g))) with s the step
// embedding and g the global condition; Mish is elementwise, so it equals
// W_s Mish(s) + (W_g Mish(g) + b). precompute_global evaluates the bracket once per global
// condition; forward(sample, timesteps, cache) then pays only W_s Mish(s) per denoising step.
// Equal to the unsplit forward up to float summation order (tests/unit/nn_unet1d_test.cpp).
#include <memory>
#include <vector>

#include "ipress/base/rng.h"
#include "ipress/nn/conv.h"
#include "ipress/nn/linear.h"
#include "ipress/nn/module.h"
#include "ipress/nn/norm.h"
#include "ipress/nn/sequential.h"

namespace ipress::nn {

struct Unet1dOptions {
  int64_t input_dim = 0;
  int64_t global_cond_dim = 0;
  int64_t diffusion_step_embed_dim = 128;
  std::vector<int64_t> down_dims = {256, 512, 1024};
  int64_t kernel_size = 5;
  int64_t n_groups = 8;
  bool cond_predict_scale = true;
};

/// x (B) -> (B, dim): [sin(x f_0..f_{h-1}), cos(x f_0..)], f_i = exp(-i ln(10000) / (h-1)), h = dim/2.
class SinusoidalPosEmb : public UnaryModule {
 public:
  explicit SinusoidalPosEmb(int64_t dim);
  std::string type_name() const override { return "SinusoidalPosEmb"; }
  Tensor forward(const Tensor& x) override;

 private:
  int64_t dim_;
};

class Conv1dBlock : public UnaryModule {
 public:
  Conv1dBlock(int64_t in, int64_t out, int64_t kernel, int64_t groups, Generator& gen);
  std::string type_name() const override { return "Conv1dBlock"; }
  Tensor forward(const Tensor& x) override { return block_->forward(x); }

 private:
  std::shared_ptr<Sequential> block_;
};

class ConditionalResidualBlock1D : public Module {
 public:
  ConditionalResidualBlock1D(int64_t in, int64_t out, int64_t cond_dim, int64_t kernel, int64_t groups,
                             bool cond_predict_scale, Generator& gen);
  std::string type_name() const override { return "ConditionalResidualBlock1D"; }
  /// x (B,in,T), cond (B,cond_dim) -> (B,out,T).
  Tensor forward(const Tensor& x, const Tensor& cond);
  /// The FiLM split of cond_encoder for cond = concat(s (B, step_dim), g): W[:, :step_dim] as its
  /// own contiguous matrix and W[:, step_dim:] Mish(g) + b, computed from the current weights.
  struct FilmSplit {
    Tensor step_weight;  // (2 out | out, step_dim)
    Tensor global_term;  // (B, 2 out | out)
  };
  FilmSplit split_film(const Tensor& mish_global, int64_t step_dim) const;
  /// forward with the FiLM vector e = step_weight Mish(s) + global_term given: mish_step is Mish(s).
  Tensor forward_split(const Tensor& x, const Tensor& mish_step, const FilmSplit& split);

 private:
  Tensor forward_film(const Tensor& x, const Tensor& e);  // e (B, 2 out | out)
  int64_t out_;
  bool scale_;
  std::shared_ptr<Conv1dBlock> block0_, block1_;
  std::shared_ptr<Linear> cond_linear_;
  std::shared_ptr<Conv1d> residual_;  // null when in == out
};

class ConditionalUnet1D : public Module {
 public:
  ConditionalUnet1D(const Unet1dOptions& options, Generator& gen);
  std::string type_name() const override { return "ConditionalUnet1D"; }
  Tensor forward(const Tensor& sample, const Tensor& timesteps, const Tensor& global_cond);

  /// The global-condition half of every FiLM Linear for global_cond (B, global_cond_dim), from
  /// the weights as they are now (recompute after any weight change). Throws when
  /// global_cond_dim == 0 (nothing to split). Meant for no-grad inference: it records no tape.
  struct GlobalCondCache {
    int64_t batch = 0;
    std::vector<nn::ConditionalResidualBlock1D::FilmSplit> blocks;  // down, mid, up order
  };
  GlobalCondCache precompute_global(const Tensor& global_cond);
  /// forward(sample, timesteps, global_cond) for the cache's global_cond (timesteps (cache.batch)).
  Tensor forward(const Tensor& sample, const Tensor& timesteps, const GlobalCondCache& cache);

  const Unet1dOptions& options() const { return options_; }
  /// The options as JSON text (for checkpoints).
  std::string config_json() const;

 private:
  struct Level {
    std::shared_ptr<ConditionalResidualBlock1D> r1, r2;
    std::shared_ptr<UnaryModule> resample;  // Downsample1d / Upsample1d, or null (Identity)
  };
  // The U-Net body; block_forward(i, block, x) runs residual block i (down, mid, up order).
  template <class BlockForward>
  Tensor run(const Tensor& sample, BlockForward&& block_forward);
  void check_sample(const Tensor& sample, const Tensor& timesteps, int64_t batch) const;

  Unet1dOptions options_;
  std::shared_ptr<Sequential> step_encoder_;
  std::vector<Level> down_, up_;
  std::vector<std::shared_ptr<ConditionalResidualBlock1D>> mid_;
  std::shared_ptr<Sequential> final_conv_;
};

}  // namespace ipress::nn
