#include "ipress/optim/schedule.h"

#include <algorithm>
#include <cmath>
#include <string>

#include "ipress/base/error.h"

namespace ipress::optim {

double cosine_warmup_factor(int64_t step, int64_t warmup, int64_t total, double num_cycles) {
  if (step < warmup) return double(step) / double(std::max<int64_t>(1, warmup));
  const double progress = double(step - warmup) / double(std::max<int64_t>(1, total - warmup));
  return std::max(0.0, 0.5 * (1.0 + std::cos(M_PI * num_cycles * 2.0 * progress)));
}

CosineWarmupSchedule::CosineWarmupSchedule(double base_lr, int64_t warmup, int64_t total, double cycles)
    : base_lr_(base_lr), warmup_(warmup), total_(total), cycles_(cycles) {
  if (!(base_lr >= 0.0) || warmup < 0 || total < warmup)
    throw Error("CosineWarmupSchedule: need base_lr >= 0 and 0 <= warmup_steps <= total_steps, got lr " +
                std::to_string(base_lr) + ", warmup " + std::to_string(warmup) + ", total " + std::to_string(total));
}

double CosineWarmupSchedule::lr(int64_t step) const {
  return base_lr_ * cosine_warmup_factor(step, warmup_, total_, cycles_);
}

}  // namespace ipress::optim
