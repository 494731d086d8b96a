#pragma once
// Gradient-norm clipping as torch.nn.utils.clip_grad_norm_ (norm_type 2): the total L2 norm of
// all defined gradients; if it exceeds max_norm every gradient is scaled by
// max_norm / (total + 1e-6). Parameters without a gradient are ignored.
#include <vector>

#include "ipress/core/tensor.h"

namespace ipress::optim {

/// Returns the total norm before clipping. max_norm must be > 0.
double clip_grad_norm_(const std::vector<Tensor>& params, double max_norm);

}  // namespace ipress::optim
