#pragma once
// An AST (ast/click_detector.h checkpoint) listening to the live mic stream (eval/live_audio.h):
// per control tick the window the policy may hear (latency_s before "now") -> fbank -> the
// checkpoint's normalisation -> AST forward (eval mode, no tape) -> pooled embedding (D) and
// logits (C), the same quantities data/feature_cache.h stores per step; predicted state =
// sigmoid(logit 0) >= click.threshold (0.5 when the checkpoint has none; meaningful for the
// one-logit click detector). With latency = one control period, the window at tick t+1 is the
// cache's window of step t (tests/unit/eval_live_audio_test.cpp).
// Each instance owns its model copy (one per evaluation worker). Errors: those of
// ast::load_ast_checkpoint and LiveAudio.
#include <memory>
#include <string>
#include <vector>

#include "ipress/ast/click_detector.h"
#include "ipress/eval/live_audio.h"

namespace ipress::eval {

struct LiveAstOutput {
  std::vector<float> embedding;  // (D), pooled as LiveAst's pooling
  std::vector<float> logits;     // (C)
};

class LiveAst {
 public:
  /// pooling: which vector compute() returns as the embedding (the policy's PolicyConfig::ast_pooling).
  LiveAst(const std::string& ast_path, double latency_s, nn::AstPooling pooling = nn::AstPooling::Cls);
  void reset(const std::vector<float>& preroll) { live_->reset(preroll); }
  void push(const std::vector<float>& block) { live_->push(block); }
  /// AST outputs of the current window. With embedding false the embedding is left empty (for a
  /// caller that reads the logits alone). The last layer runs for the summary tokens alone unless
  /// the embedding is the patch tokens' maximum (the same bits either way).
  LiveAstOutput compute(bool embedding = true);
  /// 1 if sigmoid(out.logits[0]) >= threshold(), else 0.
  float predicted_state(const LiveAstOutput& out) const;
  double threshold() const { return threshold_; }
  const ast::AstCheckpoint& checkpoint() const { return ck_; }
  const LiveAudio& audio() const { return *live_; }

 private:
  ast::AstCheckpoint ck_;
  std::unique_ptr<LiveAudio> live_;
  double threshold_ = 0.5;
  nn::AstPooling pooling_ = nn::AstPooling::Cls;
};

}  // namespace ipress::eval
