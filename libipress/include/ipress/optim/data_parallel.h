#pragma once
// Data-parallel training over the ranks of an MPI job (base/dist.h): each rank computes the loss of
// its shard of every batch, pre-scaled by shard / global batch size, so that the SUM of the ranks'
// gradients is the gradient of the one-process loss (a mean over the global batch); every rank then
// takes the same optimiser step. Without a job (one process) every call here is a no-op.
#include <cstdint>
#include <string>
#include <vector>

#include "ipress/core/tensor.h"
#include "ipress/nn/module.h"
#include "ipress/optim/adam.h"

namespace ipress::optim {

/// Sums the parameters' gradients over the ranks in flat buckets of at most bucket_floats values
/// (one MPI_Allreduce each). A parameter without a gradient on a rank (e.g. a rank whose shard was
/// empty) counts as zeros there; after reduce() a parameter has a gradient if any rank gave it one.
class GradientReducer {
 public:
  explicit GradientReducer(std::vector<Tensor> params, int64_t bucket_floats = int64_t(1) << 22);
  void reduce();
  /// Values summed per reduce() (gradients plus one presence flag per parameter).
  int64_t floats_per_reduce() const { return floats_; }

 private:
  std::vector<Tensor> params_;
  int64_t bucket_floats_;
  int64_t floats_ = 0;
  std::vector<float> bucket_;
};

/// 64-bit FNV-1a hash of the parameters' and buffers' bytes in state_dict order.
uint64_t state_hash(const nn::Module& module);
/// Throws ipress::Error naming the first rank whose module differs from rank 0's (by state_hash):
/// "<what>: rank r starts from other weights than rank 0".
void check_same_start(const nn::Module& module, const std::string& what);
/// Rank 0's parameters and buffers onto every rank (same architecture everywhere).
void broadcast_module(nn::Module& module);
/// Rank 0's optimiser state (moments and step counts) onto every rank.
void broadcast_optimizer(Adam& optimizer);

/// The one-process sum of a per-shard value (e.g. the pre-scaled loss): allreduce of one double.
double sum_over_ranks(double value);

}  // namespace ipress::optim
