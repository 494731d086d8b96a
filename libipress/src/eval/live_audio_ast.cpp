#include "ipress/eval/live_audio_ast.h"

#include <cmath>

#include "ipress/base/error.h"
#include "ipress/core/autograd.h"

namespace ipress::eval {

LiveAst::LiveAst(const std::string& ast_path, double latency_s, nn::AstPooling pooling)
    : ck_(ast::load_ast_checkpoint(ast_path)), pooling_(pooling) {
  LiveAudioConfig c;
  c.latency_s = latency_s;
  c.norm = ck_.norm;
  live_ = std::make_unique<LiveAudio>(c);
  auto it = ck_.meta.extra.find("click.threshold");
  if (it != ck_.meta.extra.end()) threshold_ = std::stod(it->second);
  ck_.model->eval();
}

LiveAstOutput LiveAst::compute(bool embedding) {
  NoGradGuard no_grad;
  const Tensor x = from_vector(live_->features(), {1, live_->num_frames(), live_->num_bins()});
  const bool patches = embedding && pooling_ == nn::AstPooling::PatchMax;
  const nn::AstOutput out = ck_.model->forward(x, patches ? nn::AstTokens::All : nn::AstTokens::Summary);
  return {embedding ? nn::ast_pooled(out, pooling_).to_vector() : std::vector<float>{}, out.logits.to_vector()};
}

float LiveAst::predicted_state(const LiveAstOutput& out) const {
  if (out.logits.empty()) throw Error("LiveAst: no logits to threshold");
  const double p = 1.0 / (1.0 + std::exp(-static_cast<double>(out.logits[0])));
  return p >= threshold_ ? 1.0f : 0.0f;
}

}  // namespace ipress::eval
