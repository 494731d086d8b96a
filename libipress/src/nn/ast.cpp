#include "ipress/nn/ast.h"

#include <cmath>
#include <nlohmann/json.hpp>

#include "ipress/base/error.h"
#include "ipress/core/autograd.h"
#include "ipress/core/ops.h"

namespace ipress::nn {
namespace {

/// A named module that only groups parameters/children (HF's nesting, e.g. "intermediate").
class Group : public Module {
 public:
  explicit Group(std::string type) : type_(std::move(type)) {}
  std::string type_name() const override { return type_; }
  using Module::register_module;
  using Module::register_parameter;

 private:
  std::string type_;
};

/// normal(0, std) truncated at +-2 std (redrawn outside), in row-major order.
void trunc_normal_(Tensor& t, double stddev, Generator& gen) {
  float* p = t.data();
  for (int64_t i = 0; i < t.numel(); ++i) {
    double z;
    do z = gen.normal(); while (std::fabs(z) > 2.0);
    p[i] = float(z * stddev);
  }
}

std::shared_ptr<Linear> hf_linear(int64_t in, int64_t out, Generator& gen) {
  auto l = std::make_shared<Linear>(LinearOptions{in, out, true}, gen);
  trunc_normal_(l->weight, 0.02, gen);
  l->bias.fill_(0.f);
  return l;
}

std::shared_ptr<LayerNorm> hf_layernorm(int64_t dim, float eps) {
  return std::make_shared<LayerNorm>(LayerNormOptions{{dim}, eps, true});
}

void require_positive(const char* field, int64_t v) {
  if (v <= 0) throw Error(std::string("AstConfig: ") + field + " must be positive, got " + std::to_string(v));
}

}  // namespace

// ---- config -------------------------------------------------------------------------------

int64_t AstConfig::f_dim() const { return (num_mel_bins - patch_size) / fstride + 1; }
int64_t AstConfig::t_dim() const { return (max_length - patch_size) / tstride + 1; }

void AstConfig::validate() const {
  require_positive("num_layers", num_layers);
  require_positive("hidden_size", hidden_size);
  require_positive("num_heads", num_heads);
  require_positive("mlp_ratio", mlp_ratio);
  require_positive("patch_size", patch_size);
  require_positive("fstride", fstride);
  require_positive("tstride", tstride);
  require_positive("num_classes", num_classes);
  if (hidden_size % num_heads != 0)
    throw Error("AstConfig: hidden_size " + std::to_string(hidden_size) + " is not divisible by num_heads " +
                std::to_string(num_heads));
  if (max_length < patch_size || num_mel_bins < patch_size)
    throw Error("AstConfig: input " + std::to_string(max_length) + " frames x " + std::to_string(num_mel_bins) +
                " mel bins is smaller than one " + std::to_string(patch_size) + "x" +
                std::to_string(patch_size) + " patch");
  if (!(layer_norm_eps > 0.f)) throw Error("AstConfig: layer_norm_eps must be positive");
}

std::string AstConfig::to_json() const {
  nlohmann::ordered_json j;
  j["num_layers"] = num_layers;
  j["hidden_size"] = hidden_size;
  j["num_heads"] = num_heads;
  j["mlp_ratio"] = mlp_ratio;
  j["patch_size"] = patch_size;
  j["fstride"] = fstride;
  j["tstride"] = tstride;
  j["max_length"] = max_length;
  j["num_mel_bins"] = num_mel_bins;
  j["num_classes"] = num_classes;
  j["layer_norm_eps"] = layer_norm_eps;
  return j.dump();
}

AstConfig AstConfig::from_json(const std::string& text) {
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(text);
  } catch (const std::exception& e) {
    throw Error(std::string("AstConfig::from_json: not JSON: ") + e.what());
  }
  if (!j.is_object()) throw Error("AstConfig::from_json: expected a JSON object, got " + text);
  AstConfig c;
  for (auto it = j.begin(); it != j.end(); ++it) {
    const std::string& k = it.key();
    const auto& v = it.value();
    if (k == "layer_norm_eps") {
      // (a double beyond float's range converts with undefined behaviour)
      if (!v.is_number() || !(std::abs(v.get<double>()) <= 3.4e38))
        throw Error("AstConfig::from_json: layer_norm_eps must be a finite float");
      c.layer_norm_eps = v.get<float>();
      continue;
    }
    int64_t* field = k == "num_layers"     ? &c.num_layers
                     : k == "hidden_size"  ? &c.hidden_size
                     : k == "num_heads"    ? &c.num_heads
                     : k == "mlp_ratio"    ? &c.mlp_ratio
                     : k == "patch_size"   ? &c.patch_size
                     : k == "fstride"      ? &c.fstride
                     : k == "tstride"      ? &c.tstride
                     : k == "max_length"   ? &c.max_length
                     : k == "num_mel_bins" ? &c.num_mel_bins
                     : k == "num_classes"  ? &c.num_classes
                                           : nullptr;
    if (!field) throw Error("AstConfig::from_json: unknown key '" + k + "'");
    if (!v.is_number_integer()) throw Error("AstConfig::from_json: '" + k + "' must be an integer");
    *field = v.get<int64_t>();
  }
  c.validate();
  return c;
}

bool AstConfig::operator==(const AstConfig& o) const {
  return num_layers == o.num_layers && hidden_size == o.hidden_size && num_heads == o.num_heads &&
         mlp_ratio == o.mlp_ratio && patch_size == o.patch_size && fstride == o.fstride &&
         tstride == o.tstride && max_length == o.max_length && num_mel_bins == o.num_mel_bins &&
         num_classes == o.num_classes && layer_norm_eps == o.layer_norm_eps;
}

AstConfig ast_preset(const std::string& name, int64_t max_length, int64_t num_mel_bins, int64_t num_classes) {
  AstConfig c;
  if (name == "ast-base") {
    c.num_layers = 12, c.hidden_size = 768, c.num_heads = 12, c.fstride = 10, c.tstride = 10;
  } else if (name == "ast-small") {
    c.num_layers = 6, c.hidden_size = 384, c.num_heads = 6, c.fstride = 10, c.tstride = 10;
  } else if (name == "ast-tiny") {
    c.num_layers = 4, c.hidden_size = 192, c.num_heads = 3, c.fstride = 16, c.tstride = 16;
  } else {
    throw Error("ast_preset: unknown preset '" + name + "' (known: ast-base, ast-small, ast-tiny)");
  }
  c.max_length = max_length;
  c.num_mel_bins = num_mel_bins;
  c.num_classes = num_classes;
  c.validate();
  return c;
}

// ---- attention ----------------------------------------------------------------------------

AstAttention::AstAttention(int64_t hidden, int64_t heads, Generator& gen) : heads_(heads) {
  auto self = register_module("attention", std::make_shared<Group>("ASTSelfAttention"));
  query = self->register_module("query", hf_linear(hidden, hidden, gen));
  key = self->register_module("key", hf_linear(hidden, hidden, gen));
  value = self->register_module("value", hf_linear(hidden, hidden, gen));
  auto out = register_module("output", std::make_shared<Group>("ASTSelfOutput"));
  output = out->register_module("dense", hf_linear(hidden, hidden, gen));
}

Tensor AstAttention::forward(const Tensor& x) { return forward_leading_rows(x, x); }

Tensor AstAttention::forward_leading_rows(const Tensor& q_in, const Tensor& kv_in) {
  const int64_t Dh = q_in.dim(2) / heads_, L = kv_in.dim(1);
  // q, k, v as HF computes them, (B, L, D) each with the heads side by side; the attention reads
  // them in place and writes its (B, r, D) output the same way (no head permutes). With r = L
  // (forward) the two leading-row products are plain linears.
  Tensor attn = scaled_dot_product_attention_heads(query->forward_leading_rows(q_in, L), key->forward(kv_in),
                                                   value->forward(kv_in), heads_,
                                                   float(1.0 / std::sqrt(double(Dh))));
  return output->forward_leading_rows(attn, L);
}

// ---- layer --------------------------------------------------------------------------------

AstLayer::AstLayer(const AstConfig& c, Generator& gen) {
  attention = register_module("attention", std::make_shared<AstAttention>(c.hidden_size, c.num_heads, gen));
  auto inter = register_module("intermediate", std::make_shared<Group>("ASTIntermediate"));
  intermediate = inter->register_module("dense", hf_linear(c.hidden_size, c.intermediate_size(), gen));
  auto out = register_module("output", std::make_shared<Group>("ASTOutput"));
  output = out->register_module("dense", hf_linear(c.intermediate_size(), c.hidden_size, gen));
  layernorm_before = register_module("layernorm_before", hf_layernorm(c.hidden_size, c.layer_norm_eps));
  layernorm_after = register_module("layernorm_after", hf_layernorm(c.hidden_size, c.layer_norm_eps));
}

Tensor AstLayer::forward(const Tensor& x) {
  Tensor h = add(x, attention->forward(layernorm_before->forward(x)));
  Tensor m = output->forward(gelu(intermediate->forward(layernorm_after->forward(h))));
  return add(h, m);
}

namespace {

// (B, r, D) -> (B, L, D): the rows followed by zero rows.
Tensor pad_rows(const Tensor& x, int64_t L) {
  if (x.dim(1) == L) return x;
  return concat({x, zeros(Shape{x.dim(0), L - x.dim(1), x.dim(2)})}, 1);
}

}  // namespace

Tensor AstLayer::forward_first(const Tensor& x, int64_t rows) {
  if (x.ndim() != 3 || rows < 1 || rows > x.dim(1))
    throw Error("ASTLayer::forward_first: " + std::to_string(rows) + " rows of " + shape_str(x));
  if (rows == x.dim(1)) return forward(x);
  const int64_t L = x.dim(1);
  // What forward(x) computes for the first rows, with every sum over rows (the weight and bias
  // gradients of the products and of layernorm_after) formed as over all L rows per item: in
  // forward(x) the other rows' output gradients are 0, so the sums have the same terms in the same
  // blocks and order. The products run on the first rows alone (linear_leading_rows keeps the
  // blocks); the layer norm runs on the rows padded with zeros (it is cheap).
  const Tensor n = layernorm_before->forward(x);
  Tensor h = add(narrow(x, 1, 0, rows), attention->forward_leading_rows(narrow(n, 1, 0, rows), n));
  Tensor u = narrow(layernorm_after->forward(pad_rows(h, L)), 1, 0, rows);
  Tensor m = output->forward_leading_rows(gelu(intermediate->forward_leading_rows(u, L)), L);
  return add(h, m);
}

// ---- model --------------------------------------------------------------------------------

AST::AST(const AstConfig& config, Generator& gen) : config_(config) {
  config_.validate();
  const AstConfig& c = config_;
  const int64_t D = c.hidden_size;
  auto body = register_module("audio_spectrogram_transformer", std::make_shared<Group>("ASTModel"));
  auto emb = body->register_module("embeddings", std::make_shared<Group>("ASTEmbeddings"));
  Tensor cls = empty({1, 1, D}), dist = empty({1, 1, D}), pos = empty({1, c.num_tokens(), D});
  trunc_normal_(cls, 0.02, gen);
  trunc_normal_(dist, 0.02, gen);
  cls_token = emb->register_parameter("cls_token", cls);
  distillation_token = emb->register_parameter("distillation_token", dist);
  auto patches = emb->register_module("patch_embeddings", std::make_shared<Group>("ASTPatchEmbeddings"));
  Conv2dOptions po;
  po.in_channels = 1;
  po.out_channels = D;
  po.kernel_size = {c.patch_size, c.patch_size};
  po.stride = {c.fstride, c.tstride};
  patch_projection = patches->register_module("projection", std::make_shared<Conv2d>(po, gen));
  trunc_normal_(patch_projection->weight, 0.02, gen);
  patch_projection->bias.fill_(0.f);
  trunc_normal_(pos, 0.02, gen);
  position_embeddings = emb->register_parameter("position_embeddings", pos);

  auto encoder = body->register_module("encoder", std::make_shared<Group>("ASTEncoder"));
  auto list = encoder->register_module("layer", std::make_shared<ModuleList>());
  for (int64_t i = 0; i < c.num_layers; ++i) layers.push_back(list->push_back(std::make_shared<AstLayer>(c, gen)));
  final_layernorm = body->register_module("layernorm", hf_layernorm(D, c.layer_norm_eps));

  auto head = register_module("classifier", std::make_shared<Group>("ASTMLPHead"));
  head_layernorm = head->register_module("layernorm", hf_layernorm(D, c.layer_norm_eps));
  head_dense = head->register_module("dense", hf_linear(D, c.num_classes, gen));
}

void AST::reset_head(Generator& gen) {
  NoGradGuard no_grad;
  head_layernorm->weight.fill_(1.f);
  head_layernorm->bias.fill_(0.f);
  trunc_normal_(head_dense->weight, 0.02, gen);
  head_dense->bias.fill_(0.f);
}

Tensor AST::encode(const Tensor& fbank, AstTokens which) {
  const AstConfig& c = config_;
  if (!fbank.defined() || fbank.ndim() != 3 || fbank.dim(1) != c.max_length || fbank.dim(2) != c.num_mel_bins)
    throw Error("AST: expected fbank (B, " + std::to_string(c.max_length) + ", " + std::to_string(c.num_mel_bins) +
                ") (frames x mel bins), got " + shape_str(fbank));
  const int64_t B = fbank.dim(0), D = c.hidden_size;
  // (B,T,F) -> (B,1,F,T): height is frequency, width is time.
  Tensor x = unsqueeze(transpose(fbank, 1, 2), 1);
  Tensor p = patch_projection->forward(x);             // (B, D, f_dim, t_dim)
  Tensor tokens = transpose(flatten(p, 2), 1, 2);       // (B, f_dim*t_dim, D), frequency-major
  Tensor cls = broadcast_to(cls_token, {B, 1, D});
  Tensor dist = broadcast_to(distillation_token, {B, 1, D});
  Tensor h = add(concat({cls, dist, tokens}, 1), position_embeddings);
  if (which == AstTokens::All) {
    for (auto& layer : layers) h = layer->forward(h);
    return final_layernorm->forward(h);
  }
  const int64_t L = h.dim(1);
  for (size_t i = 0; i + 1 < layers.size(); ++i) h = layers[i]->forward(h);
  h = layers.back()->forward_first(h, 2);
  return narrow(final_layernorm->forward(pad_rows(h, L)), 1, 0, 2);  // its weight sums as AstTokens::All's
}

Tensor AST::classify(const Tensor& embedding) {
  if (!embedding.defined() || embedding.ndim() != 2 || embedding.dim(1) != config_.hidden_size)
    throw Error("AST::classify: expected an embedding (B, " + std::to_string(config_.hidden_size) + "), got " +
                shape_str(embedding));
  return head_dense->forward(head_layernorm->forward(embedding));
}

AstOutput AST::forward(const Tensor& fbank, AstTokens tokens) {
  AstOutput out;
  out.hidden = encode(fbank, tokens);
  Tensor cls = squeeze(narrow(out.hidden, 1, 0, 1), 1);
  Tensor dist = squeeze(narrow(out.hidden, 1, 1, 1), 1);
  out.embedding = mul(add(cls, dist), 0.5f);
  out.logits = classify(out.embedding);
  return out;
}

Tensor ast_pooled(const AstOutput& out, AstPooling pooling) {
  if (pooling == AstPooling::Cls) return out.embedding;
  if (out.hidden.dim(1) <= 2)
    throw Error("ast_pooled: patch-max needs the patch tokens, and this output has none "
                "(computed with AstTokens::Summary)");
  return max(narrow(out.hidden, 1, 2, out.hidden.dim(1) - 2), 1);
}

const char* ast_pooling_name(AstPooling pooling) { return pooling == AstPooling::PatchMax ? "patch-max" : "cls"; }

AstPooling parse_ast_pooling(const std::string& name) {
  if (name == "cls") return AstPooling::Cls;
  if (name == "patch-max") return AstPooling::PatchMax;
  throw Error("unknown AST pooling '" + name + "' (known: cls, patch-max)");
}

}  // namespace ipress::nn
