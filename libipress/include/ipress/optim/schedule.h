#pragma once
// Learning-rate schedules as multipliers of a base rate, indexed by the number of optimiser
// steps already taken (PyTorch's LambdaLR after `step` calls of scheduler.step()).
// Cosine with linear warm-up = diffusers get_scheduler("cosine") /
// get_cosine_schedule_with_warmup:
//   s < warmup:  s / max(1, warmup)
//   otherwise:   max(0, 0.5 * (1 + cos(pi * 2 * num_cycles * p))),  p = (s - warmup) / max(1, total - warmup)
#include <cstdint>

namespace ipress::optim {

double cosine_warmup_factor(int64_t step, int64_t warmup_steps, int64_t total_steps, double num_cycles = 0.5);

class CosineWarmupSchedule {
 public:
  /// Throws ipress::Error for base_lr < 0, warmup_steps < 0 or total_steps < warmup_steps.
  CosineWarmupSchedule(double base_lr, int64_t warmup_steps, int64_t total_steps, double num_cycles = 0.5);
  /// The rate for the optimiser step that follows `step` completed steps.
  double lr(int64_t step) const;

 private:
  double base_lr_;
  int64_t warmup_, total_;
  double cycles_;
};

}  // namespace ipress::optim
