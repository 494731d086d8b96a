// evaluate_checkpoint: a trained Diffusion Policy through the evaluation loop (eval/rollouts.h).
#include <filesystem>
#include <memory>
#include <vector>

#include "ipress/core/error.h"
#include "ipress/core/rng.h"
#include "ipress/diffusion/policy.h"
#include "ipress/eval/rollouts.h"
#include "ipress/io/checkpoint.h"
#include "ipress/sim/sim_cell.h"

namespace ipress::eval {
namespace {

// sim::Policy over a DiffusionPolicy: keeps the last To observations and samples an action each tick.
class DiffusionAdapter : public sim::Policy {
 public:
  explicit DiffusionAdapter(std::shared_ptr<diffusion::DiffusionPolicy> policy) : policy_(std::move(policy)) {
    policy_->eval();
  }
  void reset(uint64_t seed, const sim::Observation&) override {
    gen_ = Generator::derive(seed, 300);
    history_.clear();
  }
  std::array<double, 3> act(const sim::Observation& obs) override {
    const auto& c = policy_->config();
    diffusion::ObsFrame f;
    f.rgb = obs.rgb;
    if (c.strategy == diffusion::Strategy::Oracle) f.low_dim = {static_cast<float>(obs.button_state)};
    history_.push_back(std::move(f));
    const size_t keep = static_cast<size_t>(std::max<int64_t>(1, c.horizons.n_obs_steps));
    if (history_.size() > keep) history_.erase(history_.begin(), history_.end() - static_cast<std::ptrdiff_t>(keep));
    const diffusion::ActResult r = policy_->act(history_, gen_);
    if (r.action.size() != 3) throw Error("evaluate: the policy returned " + std::to_string(r.action.size()) + " action values, expected 3");
    return {r.action[0], r.action[1], r.action[2]};
  }

 private:
  std::shared_ptr<diffusion::DiffusionPolicy> policy_;
  std::vector<diffusion::ObsFrame> history_;
  Generator gen_{0};
};

}  // namespace

EvaluationSummary evaluate_checkpoint(EvaluateOptions options, const std::string& path) {
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) throw Error(path + ": policy checkpoint not found");
  const io::CheckpointMeta meta = io::read_checkpoint_meta(path);
  if (meta.model_type != diffusion::kPolicyModelType)
    throw Error(path + ": holds a '" + meta.model_type + "' checkpoint, not a policy (" + diffusion::kPolicyModelType +
                "; policies are written by `ipress train-policy`)");
  const diffusion::PolicyConfig config = diffusion::PolicyConfig::from_json(meta.model_config);
  const std::string strategy = diffusion::strategy_name(config.strategy);
  if (config.strategy != diffusion::Strategy::VisionOnly && config.strategy != diffusion::Strategy::Oracle)
    throw Error(path + ": strategy '" + strategy + "' needs the live AST path (click detector on the mic stream), "
                "which evaluate does not wire in yet; vision-only and oracle policies can be evaluated");
  if (config.action_dim != 3) throw Error(path + ": action_dim " + std::to_string(config.action_dim) + ", expected 3");
  options.cell.image_height = static_cast<int>(config.image_height);
  options.cell.image_width = static_cast<int>(config.image_width);
  if (options.policy_name.empty()) options.policy_name = std::filesystem::path(path).stem().string();
  options.strategy = strategy;
  // load once up front (bad files fail before any output), then one copy per further worker
  auto first = diffusion::load_policy(path);
  return evaluate_policy(options, [first, path](sim::SimCell&, int worker) -> std::unique_ptr<sim::Policy> {
    return std::make_unique<DiffusionAdapter>(worker == 0 ? first : diffusion::load_policy(path));
  });
}

}  // namespace ipress::eval
