#pragma once
// nn::MultiheadAttention as torch.nn.MultiheadAttention (no masks, no attention dropout,
// need_weights = false). Parameters: in_proj_weight (3E,E) xavier_uniform, in_proj_bias (3E)
// zeros, out_proj.weight (E,E) Linear default init, out_proj.bias (E) zeros.
// batch_first: query (N,Lq,E), key/value (N,Lk,E) -> (N,Lq,E); otherwise (L,N,E) in and out.
// Heads split E into num_heads chunks of E/num_heads; attention is the fused
// scaled_dot_product_attention_heads (heads read in place) with scale 1/sqrt(E/num_heads).
#include "ipress/base/rng.h"
#include "ipress/nn/linear.h"
#include "ipress/nn/module.h"

namespace ipress::nn {

struct MultiheadAttentionOptions {
  int64_t embed_dim = 0;
  int64_t num_heads = 1;
  bool bias = true;
  bool batch_first = true;
};

class MultiheadAttention : public UnaryModule {
 public:
  using Options = MultiheadAttentionOptions;
  MultiheadAttention(const Options& options, Generator& gen);
  std::string type_name() const override { return "MultiheadAttention"; }
  /// Self-attention: forward(x, x, x).
  Tensor forward(const Tensor& x) override;
  Tensor forward(const Tensor& query, const Tensor& key, const Tensor& value);
  const Options& options() const { return options_; }

  Tensor in_proj_weight, in_proj_bias;
  std::shared_ptr<Linear> out_proj;

 private:
  Options options_;
};

}  // namespace ipress::nn
