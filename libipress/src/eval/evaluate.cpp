// evaluate_checkpoint: a trained Diffusion Policy through the evaluation loop (eval/rollouts.h).
#include <cmath>
#include <filesystem>
#include <memory>
#include <vector>

#include "ipress/base/error.h"
#include "ipress/base/rng.h"
#include "ipress/data/feature_cache.h"
#include "ipress/diffusion/ast_features.h"
#include "ipress/diffusion/policy.h"
#include "ipress/eval/live_audio.h"
#include "ipress/eval/live_audio_ast.h"
#include "ipress/eval/rollouts.h"
#include "ipress/io/checkpoint.h"
#include "ipress/kernels/gemm.h"
#include "ipress/nn/conv.h"
#include "ipress/sim/sim_cell.h"

namespace ipress::eval {
namespace {

// cell::Policy over a DiffusionPolicy: keeps the last To observations and samples an action each tick.
// The strategy's low-dim input per tick: the true button state (oracle), the live AST's predicted
// state (soft-sensor), its embedding or logits (AST-feature strategies), nothing (vision-only).
class DiffusionAdapter : public cell::Policy {
 public:
  DiffusionAdapter(std::shared_ptr<diffusion::DiffusionPolicy> policy, std::unique_ptr<LiveAst> ast, int64_t steps,
                   bool ddpm)
      : policy_(std::move(policy)),
        ast_(std::move(ast)),
        kind_(diffusion::ast_feature_kind(policy_->config().strategy)),
        steps_(steps),
        ddpm_(ddpm),
        input_kind_(policy_->config().strategy == diffusion::Strategy::Oracle  ? "button_state"
                    : kind_ == diffusion::AstFeatureKind::Embedding           ? "embedding"
                    : kind_ == diffusion::AstFeatureKind::Logits              ? "logits"
                    : ast_                                                    ? "predicted_state"
                                                                              : "") {
    policy_->eval();
  }
  void reset(uint64_t seed, const cell::Observation& first) override {
    gen_ = Generator::derive(seed, 300);
    history_.clear();
    last_input_.clear();
    policy_->reset_cache();
    if (ast_) ast_->reset(first.mic);
  }
  std::array<double, 3> act(const cell::Observation& obs) override {
    const auto& c = policy_->config();
    diffusion::ObsFrame f;
    f.rgb = obs.rgb;
    if (c.strategy == diffusion::Strategy::Oracle) f.low_dim = {static_cast<float>(obs.button_state)};
    if (ast_) {
      if (obs.step > 0) ast_->push(obs.mic);  // step 0's mic is the pre-roll, fed at reset
      LiveAstOutput out = ast_->compute(kind_ == diffusion::AstFeatureKind::Embedding);
      if (kind_ == diffusion::AstFeatureKind::Embedding) f.low_dim = std::move(out.embedding);
      else if (kind_ == diffusion::AstFeatureKind::Logits) f.low_dim = std::move(out.logits);
      else f.low_dim = {ast_->predicted_state(out)};
    }
    last_input_ = f.low_dim;
    history_.push_back(std::move(f));
    const size_t keep = static_cast<size_t>(std::max<int64_t>(1, c.horizons.n_obs_steps));
    if (history_.size() > keep) history_.erase(history_.begin(), history_.end() - static_cast<std::ptrdiff_t>(keep));
    const diffusion::ActResult r = policy_->act(history_, gen_, steps_, ddpm_);
    if (r.action.size() != 3) throw Error("evaluate: the policy returned " + std::to_string(r.action.size()) + " action values, expected 3");
    return {r.action[0], r.action[1], r.action[2]};
  }
  std::vector<float> last_input() const override { return last_input_; }
  std::string input_kind() const override { return input_kind_; }

 private:
  std::shared_ptr<diffusion::DiffusionPolicy> policy_;
  std::unique_ptr<LiveAst> ast_;
  diffusion::AstFeatureKind kind_;
  int64_t steps_ = 0;
  bool ddpm_ = false;
  std::vector<diffusion::ObsFrame> history_;
  std::string input_kind_;  // obs/policy_input's kind (SCHEMA.md)
  std::vector<float> last_input_;
  Generator gen_{0};
};

// The AST a policy needs: --ast if given, else the path its checkpoint records; verified against
// the recorded hash, task and feature size. Returns "" for strategies without an AST.
std::string resolve_ast(const std::string& policy_path, const io::CheckpointMeta& meta,
                        const diffusion::PolicyConfig& config, const std::string& given) {
  const std::string need = diffusion::required_ast_task(config.strategy);
  if (need.empty()) return "";
  const std::string strategy = diffusion::strategy_name(config.strategy);
  const std::string what = need == "click" ? "the click detector (ast_click.safetensors from `ipress finetune-ast`)"
                                           : "the generic AST (from `ipress pretrain-ast`)";
  std::string path = given;
  if (path.empty()) {
    auto it = meta.extra.find(diffusion::kAstPathKey);
    if (it != meta.extra.end()) path = it->second;
  }
  if (path.empty())
    throw Error(policy_path + ": " + strategy + " policy is missing its AST (its checkpoint records none): pass --ast with " + what);
  std::error_code ec;
  if (!std::filesystem::exists(path, ec))
    throw Error(path + ": AST checkpoint not found" +
                (given.empty() ? std::string(" (the path recorded in ") + policy_path + "; pass --ast if it moved)" : ""));
  const std::string hash = data::file_content_hash(path);
  if (!config.feature_hash.empty() && hash != config.feature_hash)
    throw Error(path + ": AST content hash " + hash + " differs from the one " + policy_path + " was trained with (" +
                config.feature_hash + "); pass --ast with that AST (" + what + ")");
  const ast::AstCheckpoint ck = ast::load_ast_checkpoint(path);
  diffusion::check_ast_task(config.strategy, ck.task, path);
  const int64_t classes = ck.model->config().num_classes;
  switch (diffusion::ast_feature_kind(config.strategy)) {
    case diffusion::AstFeatureKind::None:
      if (classes != 1)
        throw Error(path + ": not a click detector (" + std::to_string(classes) + " classes; expected one logit)");
      break;
    case diffusion::AstFeatureKind::Embedding:
      if (ck.model->config().hidden_size != config.low_dim)
        throw Error(path + ": embedding of " + std::to_string(ck.model->config().hidden_size) + " values, but " +
                    policy_path + " takes " + std::to_string(config.low_dim));
      break;
    case diffusion::AstFeatureKind::Logits:
      if (classes != config.low_dim)
        throw Error(path + ": " + std::to_string(classes) + " logits, but " + policy_path + " takes " +
                    std::to_string(config.low_dim));
      break;
  }
  return path;
}

}  // namespace

EvaluationSummary evaluate_checkpoint(EvaluateOptions options, const std::string& path, const std::string& ast_given) {
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) throw Error(path + ": policy checkpoint not found");
  const io::CheckpointMeta meta = io::read_checkpoint_meta(path);
  if (meta.model_type != diffusion::kPolicyModelType)
    throw Error(path + ": holds a '" + meta.model_type + "' checkpoint, not a policy (" + diffusion::kPolicyModelType +
                "; policies are written by `ipress train-policy`)");
  const diffusion::PolicyConfig config = diffusion::PolicyConfig::from_json(meta.model_config);
  const std::string ast_path = resolve_ast(path, meta, config, ast_given);
  options.policy_identity =
      policy_identity(data::file_content_hash(path), ast_path.empty() ? "" : data::file_content_hash(ast_path));
  if (config.action_dim != 3) throw Error(path + ": action_dim " + std::to_string(config.action_dim) + ", expected 3");
  options.cell.image_height = static_cast<int>(config.image_height);
  options.cell.image_width = static_cast<int>(config.image_width);
  if (options.policy_name.empty()) options.policy_name = std::filesystem::path(path).stem().string();
  options.strategy = diffusion::strategy_name(config.strategy);
  if (options.training_seed.empty()) {
    auto seed = meta.extra.find("seed");
    if (seed != meta.extra.end()) options.training_seed = seed->second;
  }
  if (!ast_path.empty()) {
    LiveAudioConfig probe;
    probe.latency_s = options.audio_latency_ms / 1000.0;
    probe.mic_rate_hz = options.cell.mic.sample_rate_hz;
    const auto block = static_cast<int64_t>(std::llround(probe.mic_rate_hz / options.cell.control_rate_hz));
    const auto preroll = static_cast<int64_t>(std::llround(options.cell.mic_preroll_s * probe.mic_rate_hz));
    options.audio_latency_effective_s = measure_effective_latency(probe, preroll, block).mean_s;
  }
  // load once up front (bad files fail before any output), then one copy per further worker; at
  // --matmul-precision medium the U-Net's convolutions read bfloat16 copies of their weights
  // (which no longer change), half the bytes of a batch-1 denoising step
  auto load = [](const std::string& p) {
    std::shared_ptr<diffusion::DiffusionPolicy> policy = diffusion::load_policy(p);
    if (kernels::bf16_matmul_active()) nn::prepare_bf16_inference(*policy);
    return policy;
  };
  auto first = load(path);
  const double latency = options.audio_latency_ms / 1000.0;
  if (options.inference_steps < 0) throw Error("evaluate: --inference-steps must be >= 0");
  if (options.ddpm && options.inference_steps > 0)
    throw Error("evaluate: --inference-steps is DDIM's; DDPM always runs all training steps");
  const int64_t steps = options.inference_steps;
  const bool ddpm = options.ddpm;
  const nn::AstPooling pooling = first->config().ast_pooling;
  return evaluate_policy(options, [first, load, path, ast_path, latency, steps, ddpm, pooling](
                                      cell::Cell&, int worker) -> std::unique_ptr<cell::Policy> {
    std::unique_ptr<LiveAst> ast;
    if (!ast_path.empty()) ast = std::make_unique<LiveAst>(ast_path, latency, pooling);
    return std::make_unique<DiffusionAdapter>(worker == 0 ? first : load(path), std::move(ast), steps, ddpm);
  });
}

}  // namespace ipress::eval
