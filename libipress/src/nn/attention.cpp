#include "ipress/nn/attention.h"

#include <cmath>

#include "ipress/base/error.h"
#include "ipress/core/ops.h"
#include "ipress/nn/init.h"

namespace ipress::nn {

MultiheadAttention::MultiheadAttention(const Options& o, Generator& gen) : options_(o) {
  if (o.embed_dim <= 0 || o.num_heads <= 0 || o.embed_dim % o.num_heads != 0)
    throw Error("MultiheadAttention: embed_dim " + std::to_string(o.embed_dim) +
                " must be a positive multiple of num_heads " + std::to_string(o.num_heads));
  // PyTorch: out_proj is built first (Linear init), then _reset_parameters() draws
  // in_proj_weight and zeroes both biases. Parameter order is in_proj_*, then out_proj.
  Tensor w = empty({3 * o.embed_dim, o.embed_dim});
  in_proj_weight = register_parameter("in_proj_weight", w);
  if (o.bias) in_proj_bias = register_parameter("in_proj_bias", zeros({3 * o.embed_dim}));
  out_proj = register_module("out_proj",
                             std::make_shared<Linear>(LinearOptions{o.embed_dim, o.embed_dim, o.bias}, gen));
  init::xavier_uniform_(in_proj_weight, gen);
  if (o.bias) out_proj->bias.fill_(0.f);
}

Tensor MultiheadAttention::forward(const Tensor& x) { return forward(x, x, x); }

Tensor MultiheadAttention::forward(const Tensor& query, const Tensor& key, const Tensor& value) {
  const int64_t E = options_.embed_dim, H = options_.num_heads, Dh = E / H;
  for (const Tensor* t : {&query, &key, &value})
    if (t->ndim() != 3 || t->dim(2) != E)
      throw Error("MultiheadAttention(" + std::to_string(E) + "): inputs must be 3-D with last dim " +
                  std::to_string(E) + ", got query " + shape_str(query) + ", key " + shape_str(key) +
                  ", value " + shape_str(value));
  Tensor q_in = options_.batch_first ? query : transpose(query, 0, 1);
  Tensor k_in = options_.batch_first ? key : transpose(key, 0, 1);
  Tensor v_in = options_.batch_first ? value : transpose(value, 0, 1);
  const int64_t N = q_in.dim(0), Lk = k_in.dim(1);
  if (k_in.dim(0) != N || v_in.dim(0) != N || v_in.dim(1) != Lk)
    throw Error("MultiheadAttention: batch/length mismatch between query " + shape_str(query) +
                ", key " + shape_str(key) + " and value " + shape_str(value));
  auto project = [&](const Tensor& x, int64_t chunk) {  // (N,L,E), heads side by side
    Tensor w = narrow(in_proj_weight, 0, chunk * E, E);
    Tensor b = in_proj_bias.defined() ? narrow(in_proj_bias, 0, chunk * E, E) : Tensor();
    return linear(x, w, b);
  };
  Tensor attn = scaled_dot_product_attention_heads(project(q_in, 0), project(k_in, 1),
                                                   project(v_in, 2), H,
                                                   float(1.0 / std::sqrt(double(Dh))));
  Tensor out = out_proj->forward(attn);
  return options_.batch_first ? out : transpose(out, 0, 1);
}

}  // namespace ipress::nn
