#pragma once
// nn::AST: the Audio Spectrogram Transformer (Gong et al. 2021) with Hugging Face's
// ASTForAudioClassification semantics and parameter names (see /work/shared/reference/ast.md 2-3),
// so HF checkpoints load by name (io/ast_import.h):
//   fbank (B, T=max_length, F=num_mel_bins)  -> unsqueeze + transpose -> (B, 1, F, T)
//   patches  = Conv2d(1, D, 16x16, stride (fstride, tstride)), no padding -> (B, D, f_dim, t_dim),
//              flattened frequency-major (token p = f * t_dim + t)        -> (B, f_dim*t_dim, D)
//   tokens   = [cls, dist, patches] + position_embeddings (1, 2 + f_dim*t_dim, D)
//   layers   = pre-norm blocks: h = x + Attn(LN_before(x)); y = h + FC2(GELU(FC1(LN_after(h))))
//              (MHA with q/k/v bias, scale 1/sqrt(D/heads), fused attention op; exact erf GELU)
//   hidden   = LayerNorm(y)                                   (B, L, D)  "last_hidden_state"
//   embedding= (hidden[:,0] + hidden[:,1]) / 2                (B, D)     pooled output (the
//              paper's penultimate-layer features)
//   logits   = Linear(LayerNorm(embedding))                   (B, num_classes)
// No dropout anywhere (HF's AudioSet configs use 0). All LayerNorms use config.layer_norm_eps
// (HF: 1e-12; the original code uses 1e-6 in the blocks and 1e-5 in the head).
// Initialisation (HF _init_weights): Linear/Conv2d weights and cls/dist/position embeddings from a
// normal(0, 0.02) truncated at +-2 std, biases 0, LayerNorm 1/0, from the given Generator.
// forward() throws ipress::Error naming the expected and actual shape for any other input.
#include <cstdint>
#include <memory>
#include <string>

#include "ipress/base/rng.h"
#include "ipress/nn/conv.h"
#include "ipress/nn/linear.h"
#include "ipress/nn/module.h"
#include "ipress/nn/norm.h"

namespace ipress::nn {

struct AstConfig {
  int64_t num_layers = 12;
  int64_t hidden_size = 768;
  int64_t num_heads = 12;
  int64_t mlp_ratio = 4;  // intermediate size = mlp_ratio * hidden_size
  int64_t patch_size = 16;
  int64_t fstride = 10;
  int64_t tstride = 10;
  int64_t max_length = 298;  // input frames T (3 s at 16 kHz)
  int64_t num_mel_bins = 128;
  int64_t num_classes = 527;
  float layer_norm_eps = 1e-12f;

  /// Patch grid: f_dim = (F - 16)/fstride + 1, t_dim = (T - 16)/tstride + 1.
  int64_t f_dim() const;
  int64_t t_dim() const;
  int64_t num_patches() const { return f_dim() * t_dim(); }
  int64_t num_tokens() const { return num_patches() + 2; }
  int64_t intermediate_size() const { return mlp_ratio * hidden_size; }
  /// Throws ipress::Error naming the field if any value is unusable (non-positive, hidden_size
  /// not divisible by num_heads, input smaller than one patch, ...).
  void validate() const;
  /// Compact JSON of every field (what checkpoints store as ipress.model_config).
  std::string to_json() const;
  /// Parses to_json()'s output (unknown keys throw; missing keys keep their defaults).
  static AstConfig from_json(const std::string& json);
  bool operator==(const AstConfig& o) const;
};

/// Presets: "ast-base" (12 layers, 768, 12 heads, stride 10/10: 12x29 = 348 patches + 2 = 350
/// tokens for 298 x 128), "ast-small" (6, 384, 6, stride 10/10), "ast-tiny" (4, 192, 3, stride
/// 16/16). Input size and class count are the caller's. Unknown names throw listing the known ones.
AstConfig ast_preset(const std::string& name, int64_t max_length = 298, int64_t num_mel_bins = 128,
                     int64_t num_classes = 527);

/// HF ASTSelfAttention + ASTSelfOutput: children attention.{query,key,value} and output.dense.
class AstAttention : public Module {
 public:
  AstAttention(int64_t hidden, int64_t heads, Generator& gen);
  std::string type_name() const override { return "ASTAttention"; }
  /// x (B, L, D) -> (B, L, D).
  Tensor forward(const Tensor& x);
  /// Queries from q_in (B, r, D), the first r rows of kv_in (B, L, D), keys and values from
  /// kv_in -> (B, r, D); the query and output projections through Linear::forward_leading_rows.
  /// forward(x) is forward_leading_rows(x, x).
  Tensor forward_leading_rows(const Tensor& q_in, const Tensor& kv_in);
  std::shared_ptr<Linear> query, key, value, output;
  int64_t heads() const { return heads_; }

 private:
  int64_t heads_;
};

/// HF ASTLayer: attention, intermediate.dense, output.dense, layernorm_before, layernorm_after.
class AstLayer : public Module {
 public:
  AstLayer(const AstConfig& config, Generator& gen);
  std::string type_name() const override { return "ASTLayer"; }
  Tensor forward(const Tensor& x);
  /// The output's first `rows` tokens (B, rows, D) only, for a caller that reads no other: every
  /// token is still attended to, but the queries, the MLP and the residuals run for those rows
  /// alone. The rows and every parameter gradient are forward(x)'s bits (nn_ast_test).
  Tensor forward_first(const Tensor& x, int64_t rows);
  std::shared_ptr<AstAttention> attention;
  std::shared_ptr<Linear> intermediate, output;
  std::shared_ptr<LayerNorm> layernorm_before, layernorm_after;
};

/// How one vector per window is read from the last layer for a policy (DESIGN.md 7):
///   Cls       (hidden[:,0] + hidden[:,1]) / 2: the pooled output the head classifies (AST's).
///   PatchMax  per channel, the maximum over the patch tokens: an event that moves one token
///             far sets the vector for as long as it stays in the window, however brief it is
///             and however long the window (max-pooling over time is how audio taggers such as
///             PANNs keep short events). bench/RESULTS.md, "Study", session 16.
enum class AstPooling { Cls, PatchMax };
/// "cls" / "patch-max".
const char* ast_pooling_name(AstPooling pooling);
/// Inverse of ast_pooling_name; throws ipress::Error listing the names otherwise.
AstPooling parse_ast_pooling(const std::string& name);

/// Which tokens of the last layer AST::forward computes:
///   All      every token (hidden is (B, L, D)); what ast_pooled's PatchMax reads.
///   Summary  the cls and distillation tokens alone (hidden is (B, 2, D)): all the embedding and
///            the logits read. The last layer's queries, MLP and residuals then run for 2 rows
///            instead of L (its keys and values still for all L): for the quick detector (ast-tiny,
///            386 tokens) a train step takes 19 % less time and a forward 17 % less (bm_ast). The
///            embedding, the logits and every gradient are All's bits (nn_ast_test).
enum class AstTokens { All, Summary };

/// What AST::forward returns.
struct AstOutput {
  Tensor hidden;     // (B, L, D) after the final LayerNorm ((B, 2, D) for AstTokens::Summary)
  Tensor embedding;  // (B, D) = (hidden[:,0] + hidden[:,1]) / 2
  Tensor logits;     // (B, num_classes)
};

/// The vector a policy reads: embedding (Cls), or max over l >= 2 of hidden[:, l] (PatchMax,
/// computed here, so that forward, which training runs, does no work for it). PatchMax throws
/// ipress::Error on an output computed with AstTokens::Summary (it has no patch tokens).
Tensor ast_pooled(const AstOutput& out, AstPooling pooling);

class AST : public Module {
 public:
  AST(const AstConfig& config, Generator& gen);
  std::string type_name() const override { return "ASTForAudioClassification"; }

  /// fbank (B, max_length, num_mel_bins) -> hidden, embedding, logits.
  AstOutput forward(const Tensor& fbank, AstTokens tokens = AstTokens::All);
  /// Encoder only (no head): hidden (B, L, D) after the final LayerNorm ((B, 2, D) for Summary).
  Tensor encode(const Tensor& fbank, AstTokens tokens = AstTokens::All);
  /// Head on a pooled embedding (B, D) -> logits (B, num_classes).
  Tensor classify(const Tensor& embedding);
  /// Re-initialises the head (classifier.layernorm 1/0, classifier.dense as at construction).
  void reset_head(Generator& gen);

  const AstConfig& config() const { return config_; }

  // Parameters/modules, named as HF (prefix "audio_spectrogram_transformer." for all but the head).
  Tensor cls_token, distillation_token, position_embeddings;  // (1,1,D), (1,1,D), (1,L,D)
  std::shared_ptr<Conv2d> patch_projection;                     // (D,1,16,16)
  std::vector<std::shared_ptr<AstLayer>> layers;
  std::shared_ptr<LayerNorm> final_layernorm;
  std::shared_ptr<LayerNorm> head_layernorm;
  std::shared_ptr<Linear> head_dense;

 private:
  AstConfig config_;
};

/// Prefix of every non-head parameter in HF's state dict.
constexpr const char* kAstPrefix = "audio_spectrogram_transformer.";

}  // namespace ipress::nn
