#pragma once
// Autograd-lite: grad mode, NoGradGuard, and the one hook every differentiable op uses to put
// its output on the reverse-mode tape.
//
// An op computes its output, then (if needs_grad(inputs)) calls record_op(name, out, inputs, fn).
// fn receives the gradient of `out` and returns one gradient per input, in the order of `inputs`,
// each with that input's shape, or an undefined Tensor for inputs that need none. Saved tensors
// are captured by the closure; capture op OUTPUTS as out.detach() (same storage, no cycle).
// Tensor::backward() runs the nodes in reverse topological order; a tensor used by several ops
// gets the sum of their gradients; leaves accumulate across calls. The graph is kept while its
// output tensors are alive (backward() may be called again on it, gradients add up).
#include <functional>
#include <initializer_list>
#include <vector>

#include "ipress/core/tensor.h"

namespace ipress {

/// Whether ops record on the tape on this thread (true by default).
bool grad_enabled();

/// Disables recording on this thread for its lifetime (inference, optimiser updates).
class NoGradGuard {
 public:
  NoGradGuard();
  ~NoGradGuard();
  NoGradGuard(const NoGradGuard&) = delete;
  NoGradGuard& operator=(const NoGradGuard&) = delete;

 private:
  bool previous_;
};

using BackwardFn = std::function<std::vector<Tensor>(const Tensor& grad_output)>;

/// True if grad mode is on and any defined input requires grad.
bool needs_grad(std::initializer_list<const Tensor*> inputs);
bool needs_grad(const std::vector<Tensor>& inputs);

/// Attach a tape node named `name` to `output` (a fresh op result, not a leaf marked by the
/// user). Undefined inputs are allowed (optional bias) and get no gradient.
void record_op(const char* name, Tensor& output, std::vector<Tensor> inputs, BackwardFn backward);

}  // namespace ipress
