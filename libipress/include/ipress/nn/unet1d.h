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
#include <memory>
#include <vector>

#include "ipress/core/rng.h"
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

 private:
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
  const Unet1dOptions& options() const { return options_; }
  /// The options as JSON text (for checkpoints).
  std::string config_json() const;

 private:
  struct Level {
    std::shared_ptr<ConditionalResidualBlock1D> r1, r2;
    std::shared_ptr<UnaryModule> resample;  // Downsample1d / Upsample1d, or null (Identity)
  };
  Unet1dOptions options_;
  std::shared_ptr<Sequential> step_encoder_;
  std::vector<Level> down_, up_;
  std::vector<std::shared_ptr<ConditionalResidualBlock1D>> mid_;
  std::shared_ptr<Sequential> final_conv_;
};

}  // namespace ipress::nn
