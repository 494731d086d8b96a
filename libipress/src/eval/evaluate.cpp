// evaluate_checkpoint: a trained Diffusion Policy through the evaluation loop (eval/rollouts.h).
#include <cmath>
#include <filesystem>
#include <memory>
#include <vector>

#include "ipress/audio/click_detector.h"
#include "ipress/core/autograd.h"
#include "ipress/core/error.h"
#include "ipress/core/rng.h"
#include "ipress/diffusion/policy.h"
#include "ipress/eval/live_audio.h"
#include "ipress/eval/rollouts.h"
#include "ipress/io/checkpoint.h"
#include "ipress/sim/sim_cell.h"

namespace ipress::eval {
namespace {

// The click detector on the live mic stream: predicted button state per control tick.
class SoftSensor {
 public:
  SoftSensor(const std::string& ast_path, double latency_s) : ck_(audio::load_ast_checkpoint(ast_path)) {
    LiveAudioConfig c;
    c.latency_s = latency_s;
    c.norm = ck_.norm;
    live_ = std::make_unique<LiveAudio>(c);
    auto it = ck_.meta.extra.find("click.threshold");
    if (it != ck_.meta.extra.end()) threshold_ = std::stod(it->second);
    ck_.model->eval();
  }
  void reset(const std::vector<float>& preroll) { live_->reset(preroll); }
  void push(const std::vector<float>& block) { live_->push(block); }
  float state() {
    NoGradGuard no_grad;
    const Tensor x = from_vector(live_->features(), {1, live_->num_frames(), live_->num_bins()});
    const nn::AstOutput out = ck_.model->forward(x);
    const std::vector<float> logits = out.logits.to_vector();
    const double p = 1.0 / (1.0 + std::exp(-static_cast<double>(logits.at(0))));
    return p >= threshold_ ? 1.0f : 0.0f;
  }

 private:
  audio::AstCheckpoint ck_;
  std::unique_ptr<LiveAudio> live_;
  double threshold_ = 0.5;
};

// sim::Policy over a DiffusionPolicy: keeps the last To observations and samples an action each tick.
class DiffusionAdapter : public sim::Policy {
 public:
  DiffusionAdapter(std::shared_ptr<diffusion::DiffusionPolicy> policy, std::unique_ptr<SoftSensor> sensor)
      : policy_(std::move(policy)), sensor_(std::move(sensor)) {
    policy_->eval();
  }
  void reset(uint64_t seed, const sim::Observation& first) override {
    gen_ = Generator::derive(seed, 300);
    history_.clear();
    if (sensor_) sensor_->reset(first.mic);
  }
  std::array<double, 3> act(const sim::Observation& obs) override {
    const auto& c = policy_->config();
    diffusion::ObsFrame f;
    f.rgb = obs.rgb;
    if (c.strategy == diffusion::Strategy::Oracle) f.low_dim = {static_cast<float>(obs.button_state)};
    if (sensor_) {
      if (obs.step > 0) sensor_->push(obs.mic);  // step 0's mic is the pre-roll, fed at reset
      f.low_dim = {sensor_->state()};
    }
    history_.push_back(std::move(f));
    const size_t keep = static_cast<size_t>(std::max<int64_t>(1, c.horizons.n_obs_steps));
    if (history_.size() > keep) history_.erase(history_.begin(), history_.end() - static_cast<std::ptrdiff_t>(keep));
    const diffusion::ActResult r = policy_->act(history_, gen_);
    if (r.action.size() != 3) throw Error("evaluate: the policy returned " + std::to_string(r.action.size()) + " action values, expected 3");
    return {r.action[0], r.action[1], r.action[2]};
  }

 private:
  std::shared_ptr<diffusion::DiffusionPolicy> policy_;
  std::unique_ptr<SoftSensor> sensor_;
  std::vector<diffusion::ObsFrame> history_;
  Generator gen_{0};
};

}  // namespace

EvaluationSummary evaluate_checkpoint(EvaluateOptions options, const std::string& path, const std::string& ast_path) {
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) throw Error(path + ": policy checkpoint not found");
  const io::CheckpointMeta meta = io::read_checkpoint_meta(path);
  if (meta.model_type != diffusion::kPolicyModelType)
    throw Error(path + ": holds a '" + meta.model_type + "' checkpoint, not a policy (" + diffusion::kPolicyModelType +
                "; policies are written by `ipress train-policy`)");
  const diffusion::PolicyConfig config = diffusion::PolicyConfig::from_json(meta.model_config);
  const std::string strategy = diffusion::strategy_name(config.strategy);
  const bool soft = config.strategy == diffusion::Strategy::SoftSensor;
  if (config.strategy != diffusion::Strategy::VisionOnly && config.strategy != diffusion::Strategy::Oracle && !soft)
    throw Error(path + ": strategy '" + strategy + "' needs AST features computed live in the loop, which evaluate "
                "does not wire in yet; vision-only, oracle and soft-sensor policies can be evaluated");
  if (soft) {
    if (ast_path.empty())
      throw Error(path + ": soft-sensor policy is missing its AST: pass --ast with the click detector "
                  "(ast_click.safetensors from `ipress finetune-ast`)");
    if (!std::filesystem::exists(ast_path, ec)) throw Error(ast_path + ": AST checkpoint not found");
    const audio::AstCheckpoint ck = audio::load_ast_checkpoint(ast_path);
    if (ck.task != "click" || ck.model->config().num_classes != 1)
      throw Error(ast_path + ": not a click detector (task '" + ck.task + "', " +
                  std::to_string(ck.model->config().num_classes) + " classes; expected task 'click' with one logit)");
  }
  if (config.action_dim != 3) throw Error(path + ": action_dim " + std::to_string(config.action_dim) + ", expected 3");
  options.cell.image_height = static_cast<int>(config.image_height);
  options.cell.image_width = static_cast<int>(config.image_width);
  if (options.policy_name.empty()) options.policy_name = std::filesystem::path(path).stem().string();
  options.strategy = strategy;
  // load once up front (bad files fail before any output), then one copy per further worker
  auto first = diffusion::load_policy(path);
  const double latency = options.audio_latency_s;
  return evaluate_policy(options, [first, path, soft, ast_path, latency](sim::SimCell&, int worker) -> std::unique_ptr<sim::Policy> {
    std::unique_ptr<SoftSensor> sensor;
    if (soft) sensor = std::make_unique<SoftSensor>(ast_path, latency);
    return std::make_unique<DiffusionAdapter>(worker == 0 ? first : diffusion::load_policy(path), std::move(sensor));
  });
}

}  // namespace ipress::eval
