#pragma once
// Import of Hugging Face ASTForAudioClassification (or ASTModel) weights into nn::AST, including
// checkpoints made for another input size (what the original AST code does at construction,
// /work/shared/reference/ast.md 2.2):
//   - position embeddings (1, 2 + F0*T0, D): rows 0-1 (cls, dist) kept; the patch rows, viewed as a
//     (D, F0, T0) grid in frequency-major order, are adapted first in time, then in frequency:
//     target extent smaller -> centre crop [n0/2 - n/2, + n); larger -> linear interpolation
//     (PyTorch bilinear, align_corners=False); equal -> unchanged.
//   - the source grid (F0, T0) comes from options.source_frames / source_mel_bins (with the
//     model's strides unless source_fstride/tstride are given), else from a config.json beside
//     the file (HF's max_length, num_mel_bins, frequency_stride, time_stride), else it is inferred
//     assuming the model's frequency grid (F0 = model f_dim); an impossible grid throws.
//   - head: if the checkpoint has no classifier.* tensors or its class count differs from the
//     model's, the head is freshly initialised from Generator(options.head_seed) (LayerNorm 1/0,
//     dense as AST's constructor) unless options.allow_new_head is false (then it throws).
//   - ASTModel checkpoints (names without "audio_spectrogram_transformer.") are accepted.
// Everything else is strict: any missing, unexpected or mis-shaped tensor throws ipress::Error
// naming the file and listing the keys; the model is not modified when anything throws.
// F16/BF16/F64 tensors are converted to float32.
#include <cstdint>
#include <string>

#include "ipress/core/tensor.h"
#include "ipress/io/safetensors.h"
#include "ipress/nn/ast.h"

namespace ipress::io {

struct AstImportOptions {
  int64_t source_frames = 0;    // max_length the checkpoint was made for (0: see above)
  int64_t source_mel_bins = 0;  // 0: the model's num_mel_bins
  int64_t source_fstride = 0;   // 0: the model's
  int64_t source_tstride = 0;   // 0: the model's
  bool allow_new_head = true;
  uint64_t head_seed = 0;
  /// Look for config.json next to the safetensors file when source_frames is 0.
  bool read_config_json = true;
};

struct AstImportReport {
  int64_t source_f_dim = 0, source_t_dim = 0;  // the checkpoint's patch grid
  bool position_embeddings_adapted = false;
  bool new_head = false;
  int64_t source_num_classes = 0;  // 0 if the checkpoint had no head
};

/// Loads an HF safetensors file into model (see above).
AstImportReport load_hf_ast(nn::AST& model, const std::string& path, const AstImportOptions& options = {});
/// The same from a file already in memory (no config.json lookup).
AstImportReport load_hf_ast(nn::AST& model, const SafetensorsFile& file, const AstImportOptions& options = {});

/// The architecture of the HF checkpoint at `path`, for a model taking `frames` x `mel_bins` inputs:
/// from the config.json beside it (HF ASTConfig keys hidden_size, num_hidden_layers,
/// num_attention_heads, intermediate_size, layer_norm_eps, frequency_stride, time_stride,
/// patch_size) with the class count of the file's classifier (or id2label). Returns false (config
/// untouched) when there is no config.json; throws ipress::Error naming the file for a config
/// ipress cannot build (patch size other than 16, intermediate_size not a multiple of hidden_size,
/// an activation other than gelu, a missing key). class_names gets id2label's names when present.
bool hf_model_config(const std::string& path, int64_t frames, int64_t mel_bins, nn::AstConfig& config,
                     std::vector<std::string>* class_names = nullptr);

/// Adapts position embeddings pos (1, 2 + f0*t0, D) to (1, 2 + f_dim*t_dim, D) by the rule above.
/// Throws if pos's row count is not 2 + f0*t0.
Tensor adapt_position_embeddings(const Tensor& pos, int64_t f0, int64_t t0, int64_t f_dim, int64_t t_dim);

}  // namespace ipress::io
