#pragma once
// Exponential moving average of a model's weights as Diffusion Policy's EMAModel
// (diffusion_policy/model/diffusion/ema_model.py; defaults update_after_step 0, inv_gamma 1,
// power 0.75, min 0, max 0.9999):
//   decay(k) = 0 if n <= 0 else clamp(1 - (1 + n / inv_gamma)^-power, min, max),
//   n = max(0, k - update_after_step - 1), k = number of previous updates
//   (decay 0 at the first two updates, 0.834 at n = 10, 0.9686 at n = 100, ...).
// step(model): averaged = decay * averaged + (1 - decay) * model for trainable parameters;
// parameters of BatchNorm layers and frozen parameters (requires_grad false) are copied.
// Buffers are left alone, as in Diffusion Policy (their BatchNorm running stats stay at the
// initial copy); copy_buffers = true copies them at every step instead.
#include <cstdint>

#include "ipress/nn/module.h"

namespace ipress::optim {

struct EmaOptions {
  int64_t update_after_step = 0;
  double inv_gamma = 1.0;
  double power = 0.75;
  double min_value = 0.0;
  double max_value = 0.9999;
  bool copy_buffers = false;
};

class EmaModel {
 public:
  /// `averaged` is a separate module of the same architecture holding the initial copy of the
  /// weights (e.g. averaged.load_state_dict(model.state_dict())); it is kept by reference and
  /// must outlive this object.
  explicit EmaModel(nn::Module& averaged, const EmaOptions& options = {});

  /// The decay the update after `updates_done` previous updates uses.
  double decay(int64_t updates_done) const;
  /// One update from `model` (same parameter names and shapes, else ipress::Error).
  void step(const nn::Module& model);

  int64_t optimization_step() const { return optimization_step_; }
  void set_optimization_step(int64_t k) { optimization_step_ = k; }  // when resuming
  double last_decay() const { return last_decay_; }
  nn::Module& averaged() { return averaged_; }

 private:
  nn::Module& averaged_;
  EmaOptions options_;
  int64_t optimization_step_ = 0;
  double last_decay_ = 0.0;
};

}  // namespace ipress::optim
