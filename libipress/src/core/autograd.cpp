// The tape: recording op nodes, and Tensor::backward() walking them in reverse topological order.
#include "ipress/core/autograd.h"

#include <unordered_map>
#include <unordered_set>

#include "ipress/base/error.h"
#include "ops_util.h"
#include "tensor_impl.h"

namespace ipress {
namespace {

thread_local bool g_grad_enabled = true;

// dst += src elementwise (same numel).
void add_into(Tensor& dst, const Tensor& src) {
  float* d = dst.data();
  const float* s = src.data();
  detail::parallel_for(dst.numel(), detail::kElementwiseGrain, [d, s](int64_t b, int64_t e) {
    for (int64_t i = b; i < e; ++i) d[i] += s[i];
  });
}

// Sum of two gradients without touching either (they may share storage with other gradients).
Tensor sum_of(const Tensor& a, const Tensor& b) {
  Tensor out = a.clone();
  add_into(out, b);
  return out;
}

// Whether no other handle, view or tape node shares g's buffer, so that it can be summed into in
// place or become a gradient without a copy (a backward function's fresh result, as opposed to
// one passed through from its own gradient or its saved tensors).
bool sole_owner(const Tensor& g) {
  const auto& impl = g.impl();
  return impl.use_count() == 1 && impl->storage.use_count() == 1 && !impl->grad_fn && !impl->requires_grad;
}

// leaf.grad += g; the first gradient is g itself when nothing else holds it, else a copy (so
// later in-place accumulation aliases nothing).
void accumulate_leaf(detail::TensorImpl& leaf, Tensor& g) {
  if (!leaf.grad.defined()) {
    leaf.grad = sole_owner(g) ? std::move(g) : g.clone();
  } else {
    add_into(leaf.grad, g);
  }
}

}  // namespace

detail::Node::~Node() {
  std::vector<std::shared_ptr<Node>> pending;
  auto collect = [&pending](std::vector<Tensor>& ins) {
    for (Tensor& t : ins) {
      if (t.defined() && t.impl().use_count() == 1 && t.impl()->grad_fn &&
          t.impl()->grad_fn.use_count() == 1) {
        pending.push_back(std::move(t.impl()->grad_fn));
      }
    }
    ins.clear();
  };
  collect(inputs);
  while (!pending.empty()) {
    std::shared_ptr<Node> n = std::move(pending.back());
    pending.pop_back();
    collect(n->inputs);
  }  // each n dies with empty inputs, so destruction never recurses
}

bool grad_enabled() { return g_grad_enabled; }

NoGradGuard::NoGradGuard() : previous_(g_grad_enabled) { g_grad_enabled = false; }
NoGradGuard::~NoGradGuard() { g_grad_enabled = previous_; }

bool needs_grad(std::initializer_list<const Tensor*> inputs) {
  if (!g_grad_enabled) return false;
  for (const Tensor* t : inputs)
    if (t && t->defined() && t->requires_grad()) return true;
  return false;
}

bool needs_grad(const std::vector<Tensor>& inputs) {
  if (!g_grad_enabled) return false;
  for (const Tensor& t : inputs)
    if (t.defined() && t.requires_grad()) return true;
  return false;
}

void record_op(const char* name, Tensor& output, std::vector<Tensor> inputs, BackwardFn backward) {
  if (!output.defined()) throw Error(std::string("record_op: ") + name + ": output is undefined");
  auto& impl = *output.impl();
  if (impl.grad_fn || impl.requires_grad) {
    throw Error(std::string("record_op: ") + name +
                ": output already has a tape node or is a user leaf");
  }
  for (Tensor& t : inputs) {
    if (t.defined() && !t.requires_grad()) t = Tensor();  // keep only what gradients flow to
  }
  auto node = std::make_shared<detail::Node>();
  node->name = name;
  node->inputs = std::move(inputs);
  node->backward = std::move(backward);
  impl.grad_fn = std::move(node);
}

void Tensor::backward() const {
  const auto& t = checked("backward");
  if (t.numel != 1) {
    throw Error("backward: output has shape " + t.shape.str() +
                "; pass a gradient for non-scalar outputs");
  }
  backward(ones(t.shape));
}

void Tensor::backward(const Tensor& grad_output) const {
  const auto& t = checked("backward");
  if (!grad_output.defined()) throw Error("backward: gradient is undefined");
  if (grad_output.shape() != t.shape) {
    throw Error("backward: gradient has shape " + grad_output.shape().str() +
                " but the output has shape " + t.shape.str());
  }
  if (!requires_grad()) {
    throw Error("backward: output of shape " + t.shape.str() +
                " does not require grad (no input requires grad, or it was computed under "
                "NoGradGuard)");
  }
  NoGradGuard no_grad;  // backward functions compute plain tensors
  if (!t.grad_fn) {
    Tensor g = grad_output;  // (shared with the caller: copied)
    accumulate_leaf(*impl_, g);
    return;
  }

  // Post-order DFS over nodes (iterative: graphs can be deep), then process in reverse.
  std::vector<detail::Node*> order;
  std::unordered_set<detail::Node*> visited;
  std::vector<std::pair<detail::Node*, size_t>> stack;
  stack.emplace_back(t.grad_fn.get(), 0);
  visited.insert(t.grad_fn.get());
  while (!stack.empty()) {
    auto& [node, next] = stack.back();
    if (next < node->inputs.size()) {
      const Tensor& in = node->inputs[next++];
      if (in.defined() && in.impl()->grad_fn) {
        detail::Node* child = in.impl()->grad_fn.get();
        if (visited.insert(child).second) stack.emplace_back(child, 0);
      }
    } else {
      order.push_back(node);
      stack.pop_back();
    }
  }

  std::unordered_map<detail::Node*, Tensor> grads;
  grads[t.grad_fn.get()] = grad_output;
  for (auto it = order.rbegin(); it != order.rend(); ++it) {
    detail::Node* node = *it;
    auto found = grads.find(node);
    if (found == grads.end()) continue;  // no gradient reached this node
    Tensor g = std::move(found->second);
    grads.erase(found);
    std::vector<Tensor> in_grads = node->backward(g);
    if (in_grads.size() != node->inputs.size()) {
      throw Error(std::string("backward: op '") + node->name + "' returned " +
                  std::to_string(in_grads.size()) + " gradients for " +
                  std::to_string(node->inputs.size()) + " inputs");
    }
    for (size_t i = 0; i < in_grads.size(); ++i) {
      const Tensor& in = node->inputs[i];
      Tensor& gi = in_grads[i];
      if (!in.defined() || !gi.defined()) continue;
      if (gi.shape() != in.shape()) {
        throw Error(std::string("backward: op '") + node->name + "' gave a gradient of shape " +
                    gi.shape().str() + " for input " + std::to_string(i) + " of shape " +
                    in.shape().str());
      }
      auto& in_impl = *in.impl();
      if (in_impl.grad_fn) {
        auto slot = grads.find(in_impl.grad_fn.get());
        if (slot == grads.end()) {
          grads.emplace(in_impl.grad_fn.get(), std::move(gi));
        } else if (sole_owner(slot->second)) {
          add_into(slot->second, gi);
        } else {
          slot->second = sum_of(slot->second, gi);
        }
      } else if (in_impl.requires_grad) {
        accumulate_leaf(in_impl, gi);
      }
    }
  }
}

}  // namespace ipress
