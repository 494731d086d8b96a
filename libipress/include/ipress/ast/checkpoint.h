#pragma once
// AST checkpoints, the conventions every audio stage shares (pretrain-ast writes them, finetune-ast
// reads and writes them, features / train-policy / evaluate read them), and running one over the
// 3-s windows of an episode file.
//
// Layout (io/checkpoint.h): model_type "ast", model_config = AstConfig::to_json(), extra
//   "audio.norm_mean", "audio.norm_std"  normalisation of the fbank (x - mean) / (2 std)
//   "ast.task"        "generic" (pretrain-ast) | "click" (finetune-ast)
//   "ast.classes"     JSON list of class names ("click": ["pressed"])
//   "click.threshold" the click detector's decision threshold on sigmoid(logit)
// Errors (ipress::Error naming the file): not an AST checkpoint, an input size other than the
// frontend's 298 x 128 (and every error of io/checkpoint.h).
#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "ipress/audio/ast_input.h"
#include "ipress/data/audio_windows.h"
#include "ipress/data/feature_cache.h"
#include "ipress/io/checkpoint.h"
#include "ipress/nn/ast.h"

namespace ipress::ast {

/// An AST loaded from an ipress checkpoint with its audio metadata.
struct AstCheckpoint {
  std::shared_ptr<nn::AST> model;
  io::CheckpointMeta meta;
  audio::NormStats norm;
  std::string task;                  // "generic" | "click" | "" (unknown)
  std::vector<std::string> classes;  // may be empty
};

/// Checks that cfg takes the frontend's 298 x 128 windows; throws naming `what` otherwise.
void check_frontend(const nn::AstConfig& cfg, const std::string& what);
/// Loads path (model_type must be "ast"; input size must match the frontend).
AstCheckpoint load_ast_checkpoint(const std::string& path);
/// Writes model + metadata (norm stats, task, classes, extra) atomically.
void save_ast_checkpoint(const std::string& path, const nn::AST& model, const audio::NormStats& norm,
                         const std::string& task, const std::vector<std::string>& classes, int64_t step,
                         std::map<std::string, std::string> extra = {}, const optim::Adam* optimizer = nullptr);

/// The AST's outputs for every window of `windows` (flat order), eval mode, no tape. With
/// nn::AstTokens::Summary (for callers that read only the embedding and the logits) the last layer
/// runs for the summary tokens alone and patch_max is left empty.
data::WindowOutputs infer_windows(nn::AST& model, const data::AudioWindows& windows, const audio::NormStats& norm, int batch,
                            const std::string& progress_label = "", nn::AstTokens tokens = nn::AstTokens::All);
/// The same for the flat window indices `which` (in that order).
data::WindowOutputs infer_windows(nn::AST& model, const data::AudioWindows& windows, const std::vector<int64_t>& which,
                            const audio::NormStats& norm, int batch, const std::string& progress_label = "",
                            nn::AstTokens tokens = nn::AstTokens::All);

}  // namespace ipress::ast
