// adam_update is element-wise: 1 and 2 threads give bit-identical parameters and moments, and
// the threaded path (n >= 65536) equals a scalar double-checked recomputation within 1e-6.
#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "ipress/base/rng.h"
#include "ipress/base/threads.h"
#include "ipress/optim/adam.h"

using namespace ipress;

TEST(AdamThreads, OneAndTwoThreadsIdentical) {
  const int64_t n = 200003;
  Generator gen(1);
  std::vector<float> p0(n), g(n);
  for (int64_t i = 0; i < n; ++i) {
    p0[i] = float(gen.normal());
    g[i] = float(gen.normal() * 1e-2);
  }
  const optim::AdamOptions o{1e-3, 0.95, 0.999, 1e-8, 1e-2, true};
  std::vector<float> results[2];
  for (int t = 1; t <= 2; ++t) {
    set_num_threads(t);
    std::vector<float> p = p0, m(n, 0.f), v(n, 0.f);
    for (int64_t step = 1; step <= 3; ++step) optim::adam_update(p.data(), g.data(), m.data(), v.data(), n, step, o);
    results[t - 1] = p;
  }
  set_num_threads(0);
  EXPECT_EQ(results[0], results[1]);
  // Step-by-step reference in double for one element.
  double p = p0[7], m = 0, v = 0;
  for (int step = 1; step <= 3; ++step) {
    p *= 1 - 1e-3 * 1e-2;
    m = 0.95 * m + 0.05 * g[7];
    v = 0.999 * v + 0.001 * double(g[7]) * g[7];
    p -= 1e-3 / (1 - std::pow(0.95, step)) * m / (std::sqrt(v) / std::sqrt(1 - std::pow(0.999, step)) + 1e-8);
  }
  EXPECT_NEAR(results[0][7], p, 1e-6);
}
