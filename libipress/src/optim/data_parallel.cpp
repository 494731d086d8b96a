#include "ipress/optim/data_parallel.h"

#include <algorithm>
#include <cstring>

#include "ipress/base/dist.h"
#include "ipress/base/error.h"
#include "ipress/core/ops.h"

namespace ipress::optim {

GradientReducer::GradientReducer(std::vector<Tensor> params, int64_t bucket_floats)
    : params_(std::move(params)), bucket_floats_(std::max<int64_t>(1, bucket_floats)) {
  for (const Tensor& p : params_) floats_ += p.numel() + 1;
}

void GradientReducer::reduce() {
  if (!dist::active()) return;
  // Buckets of whole parameters in order (a parameter larger than a bucket gets one of its own),
  // each followed by one presence flag per parameter it holds.
  size_t first = 0;
  while (first < params_.size()) {
    size_t last = first;
    int64_t n = 0;
    while (last < params_.size() && (last == first || n + params_[last].numel() + 1 <= bucket_floats_))
      n += params_[last++].numel() + 1;
    bucket_.assign(size_t(n), 0.0f);
    int64_t at = 0;
    for (size_t i = first; i < last; ++i) {
      const Tensor g = params_[i].grad();
      const int64_t m = params_[i].numel();
      if (g.defined()) {
        std::memcpy(bucket_.data() + at, g.data(), sizeof(float) * size_t(m));
        bucket_[size_t(at + m)] = 1.0f;
      }
      at += m + 1;
    }
    dist::allreduce_sum(bucket_.data(), n);
    at = 0;
    for (size_t i = first; i < last; ++i) {
      const int64_t m = params_[i].numel();
      if (bucket_[size_t(at + m)] > 0) {
        Tensor g = params_[i].grad();
        if (!g.defined()) {
          g = empty(params_[i].shape());
          params_[i].set_grad(g);
        }
        std::memcpy(g.data(), bucket_.data() + at, sizeof(float) * size_t(m));
      }
      at += m + 1;
    }
    first = last;
  }
}

uint64_t state_hash(const nn::Module& module) {
  uint64_t h = 1469598103934665603ull;
  auto mix = [&](const void* p, size_t n) {
    const auto* b = static_cast<const unsigned char*>(p);
    for (size_t i = 0; i < n; ++i) h = (h ^ b[i]) * 1099511628211ull;
  };
  for (const auto& kv : module.state_dict()) {
    mix(kv.first.data(), kv.first.size());
    const Tensor& t = kv.second;
    mix(t.data(), sizeof(float) * size_t(t.numel()));
  }
  return h;
}

void check_same_start(const nn::Module& module, const std::string& what) {
  if (!dist::active()) return;
  const std::vector<uint64_t> all = dist::allgather(state_hash(module));
  for (size_t r = 1; r < all.size(); ++r)
    if (all[r] != all[0])
      throw Error(what + ": rank " + std::to_string(r) + " starts from other weights than rank 0 (state hash " +
                  std::to_string(all[r]) + " against " + std::to_string(all[0]) +
                  "): every rank must build the model from the same seed and files");
}

void broadcast_module(nn::Module& module) {
  if (!dist::active()) return;
  for (auto& kv : module.state_dict()) {
    Tensor t = kv.second;
    dist::broadcast(t.data(), int64_t(sizeof(float)) * t.numel());
  }
}

void broadcast_optimizer(Adam& optimizer) {
  if (!dist::active()) return;
  std::vector<int64_t> steps = optimizer.steps();
  dist::broadcast(steps);
  optimizer.steps() = steps;
  const auto& params = optimizer.params();
  for (size_t i = 0; i < params.size(); ++i) {
    if (steps[i] == 0) continue;  // no moments yet (as on rank 0)
    for (std::vector<Tensor>* moments : {&optimizer.exp_avg(), &optimizer.exp_avg_sq()}) {
      Tensor& m = (*moments)[i];
      if (!m.defined()) m = zeros(params[i].shape());
      dist::broadcast(m.data(), int64_t(sizeof(float)) * m.numel());
    }
  }
}

double sum_over_ranks(double value) {
  dist::allreduce_sum(&value, 1);
  return value;
}

}  // namespace ipress::optim
