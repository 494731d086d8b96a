// Data-parallel training's arithmetic without MPI (optim/data_parallel.h, base/rng.h RowSlice): the
// shards of a batch, each computed with the whole batch's random draws and weighted by its share,
// must give the whole batch's loss and gradient when summed, up to float32 summation order; and
// the pieces a job splits work with (block_of, the launcher's word split).
#include <gtest/gtest.h>

#include <cmath>
#include <map>

#include "ipress/base/dist.h"
#include "ipress/base/error.h"
#include "ipress/core/ops.h"
#include "ipress/diffusion/policy.h"
#include "ipress/optim/data_parallel.h"
#include "ipress/pipeline/runner.h"
#include "ipress/vision/color.h"
#include "ipress/vision/crop.h"

using namespace ipress;
using namespace ipress::diffusion;

namespace {

PolicyConfig small_config() {
  PolicyConfig c = preset_config("quick", Strategy::Oracle, 20, 24, 0);
  c.encoder = "tiny";
  c.feature_dim = 8;
  c.down_dims = {16, 32, 64};
  c.step_embed_dim = 16;
  return c;
}

// Rows [first, first + n) of a batch tensor along dim 0.
Tensor rows(const Tensor& t, int64_t first, int64_t n) {
  const int64_t per = t.numel() / t.dim(0);
  Shape s = t.shape();
  s[0] = n;
  return from_vector(std::vector<float>(t.data() + first * per, t.data() + (first + n) * per), s);
}

PolicyBatch slice_batch(const PolicyBatch& b, int64_t first, int64_t n, int64_t to) {
  PolicyBatch s;
  s.images = rows(b.images, first * to, n * to);
  s.low_dim = rows(b.low_dim, first, n);
  s.actions = rows(b.actions, first, n);
  return s;
}

std::map<std::string, std::vector<float>> gradients(const DiffusionPolicy& p) {
  std::map<std::string, std::vector<float>> g;
  for (const auto& [name, t] : p.named_parameters())
    if (t.grad().defined()) g[name] = t.grad().to_vector();
  return g;
}

}  // namespace

// The loss and every gradient of a batch of 7 (3 observation frames... n_obs_steps of the preset)
// against the sum of its shards {0..2} and {3..6}: the random draws (crop offsets, colour jitter,
// noise, timesteps) are the whole batch's in both, so only the order of float32 sums differs.
// Tolerance: a float32 sum of m terms is within m * 2^-24 * sum|terms| of the exact one; the
// gradient of a weight sums over the batch and over positions, so we allow 1e-5 relative to the
// gradient's largest element (observed: ~1e-7); a shard that drew other noise is off by O(1).
TEST(DataParallel, ShardsOfABatchSumToTheWholeBatchsLossAndGradient) {
  const PolicyConfig c = small_config();
  const int64_t b = 7, to = c.horizons.n_obs_steps;
  Generator init(3);
  DiffusionPolicy policy(c, init);
  policy.set_normalizers(LinearNormalizer({2.f, 2.f, 2.f}, {0.f, 0.f, 0.f}), LinearNormalizer({1.f}, {0.f}));
  policy.set_color_jitter(vision::policy_color_jitter());
  policy.train();
  Generator dg(8);
  PolicyBatch batch;
  batch.images = uniform({b * to, 3, 20, 24}, 0.f, 1.f, dg);
  batch.low_dim = uniform({b, to, 1}, 0.f, 1.f, dg);
  batch.actions = uniform({b, c.horizons.horizon, 3}, -0.1f, 0.1f, dg);

  Generator g_whole(42);
  Tensor whole = policy.compute_loss(batch, g_whole);
  whole.backward();
  const auto g_ref = gradients(policy);
  policy.zero_grad();

  double sum = 0;
  for (auto [first, n] : {std::pair<int64_t, int64_t>{0, 3}, {3, 4}}) {
    Generator g(42);  // every shard starts from the step's one stream
    Tensor part = policy.compute_loss(slice_batch(batch, first, n, to), g, RowSlice{first, b});
    part.backward();  // gradients accumulate over the shards, as the allreduce sums them
    sum += part.item();
  }
  EXPECT_NEAR(sum, whole.item(), 1e-6 * std::abs(whole.item()));
  const auto g_sum = gradients(policy);
  ASSERT_EQ(g_sum.size(), g_ref.size());
  // (a gradient that is zero in exact arithmetic, such as the keypoint logits' bias under their
  // spatial softmax, is pure rounding noise: the floor is 1e-7 of the model's largest gradient)
  float largest = 0;
  for (const auto& [name, ref] : g_ref)
    for (float v : ref) largest = std::max(largest, std::abs(v));
  for (const auto& [name, ref] : g_ref) {
    const auto& got = g_sum.at(name);
    float scale = 0;
    for (float v : ref) scale = std::max(scale, std::abs(v));
    for (size_t i = 0; i < ref.size(); ++i)
      ASSERT_NEAR(got[i], ref[i], 1e-5f * scale + 1e-7f * largest) << name << "[" << i << "]";
  }

  // the check has teeth: a shard with a stream of its own (no RowSlice) gives another loss
  Generator g0(42), g1(42);
  const double wrong = policy.compute_loss(slice_batch(batch, 0, 3, to), g0).item() * 3.0 / 7.0 +
                       policy.compute_loss(slice_batch(batch, 3, 4, to), g1).item() * 4.0 / 7.0;
  EXPECT_GT(std::abs(wrong - whole.item()), 1e-3 * std::abs(whole.item()));
}

// A slice's crops and jitter are the whole batch's rows.
TEST(DataParallel, ASlicesCropsAndJitterAreThoseOfTheWholeBatchsRows) {
  Generator dg(1);
  const Tensor images = uniform({6, 3, 10, 12}, 0.f, 1.f, dg);
  Generator a(5), b(5), c(5), d(5);
  const Tensor all = vision::random_crop(images, 8, 8, a);
  const Tensor part = vision::random_crop(rows(images, 2, 3), 8, 8, b, RowSlice{2, 6});
  EXPECT_EQ(rows(all, 2, 3).to_vector(), part.to_vector());
  const Tensor jall = vision::color_jitter(images, vision::policy_color_jitter(), c);
  const Tensor jpart = vision::color_jitter(rows(images, 4, 2), vision::policy_color_jitter(), d, RowSlice{4, 6});
  EXPECT_EQ(rows(jall, 4, 2).to_vector(), jpart.to_vector());
  Generator e(5);
  EXPECT_THROW(vision::random_crop(rows(images, 2, 3), 8, 8, e, RowSlice{4, 6}), Error);  // rows 4..6 of 6
}

TEST(DataParallel, BlocksCoverTheItemsOnceWithTheFirstRanksLonger) {
  for (int64_t n : {0, 1, 5, 64, 65}) {
    for (int ranks : {1, 2, 3, 16}) {
      int64_t next = 0;
      for (int r = 0; r < ranks; ++r) {
        const dist::Slice s = dist::block_of(n, r, ranks);
        EXPECT_EQ(s.begin, next);
        EXPECT_EQ(s.count(), n / ranks + (r < n % ranks ? 1 : 0)) << n << " over " << ranks;
        next = s.end;
      }
      EXPECT_EQ(next, n);
    }
  }
}

TEST(DataParallel, WithoutAJobTheCollectivesAreTheOneProcessValues) {
  ASSERT_FALSE(dist::active());  // the test binary is not started by mpirun
  EXPECT_EQ(dist::rank(), 0);
  EXPECT_EQ(optim::sum_over_ranks(2.5), 2.5);
  std::vector<float> v = {1, 2};
  EXPECT_EQ(dist::allgatherv(v), v);
  Generator init(3);
  DiffusionPolicy a(small_config(), init);
  Generator init2(3);
  DiffusionPolicy b(small_config(), init2);
  EXPECT_EQ(optim::state_hash(a), optim::state_hash(b));
  Generator init3(4);
  DiffusionPolicy c(small_config(), init3);
  EXPECT_NE(optim::state_hash(a), optim::state_hash(c));
}

TEST(DataParallel, TheLaunchersWordsSplitAsAShellWould) {
  using pipeline::split_command_words;
  EXPECT_EQ(split_command_words("mpirun -np 4  --hostfile H"),
            (std::vector<std::string>{"mpirun", "-np", "4", "--hostfile", "H"}));
  EXPECT_EQ(split_command_words("srun --export='A B' \"x\\\"y\" a\\ b"),
            (std::vector<std::string>{"srun", "--export=A B", "x\"y", "a b"}));
  EXPECT_TRUE(split_command_words("   ").empty());
  EXPECT_THROW(split_command_words("mpirun 'open"), Error);
}
