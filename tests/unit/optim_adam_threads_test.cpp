// adam_update is element-wise: 1 and 2 threads give bit-identical parameters and moments, and
// the threaded path (n >= 65536) equals a scalar double-checked recomputation within 1e-6. Its
// vector lanes and scalar tail give the bits of the pinned operation sequence.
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

// The update runs 16 elements at a time with AVX-512 and the rest one at a time. Both must give
// the bits of the documented operation sequence (each op rounded once, fused where stated), for
// AdamW, Adam with L2 and no decay, and for every lane position (lengths 1-40 and an odd long
// one), from moments that are not zero.
TEST(AdamThreads, VectorLanesEqualThePinnedScalarOperations) {
  const optim::AdamOptions modes[] = {{1e-3, 0.95, 0.999, 1e-8, 1e-2, true},
                                      {2e-4, 0.9, 0.99, 1e-6, 1e-1, false},
                                      {1e-3, 0.9, 0.999, 1e-8, 0.0, true}};
  Generator gen(2);
  std::vector<int64_t> lengths;
  for (int64_t n = 1; n <= 40; ++n) lengths.push_back(n);
  lengths.push_back(70001);
  for (const optim::AdamOptions& o : modes)
    for (int64_t n : lengths) {
      std::vector<float> p(n), g(n), m(n), v(n);
      for (int64_t i = 0; i < n; ++i) {
        p[i] = float(gen.normal());
        g[i] = float(gen.normal() * 1e-2);
        m[i] = float(gen.normal() * 1e-3);
        v[i] = float(std::abs(gen.normal()) * 1e-5);
      }
      std::vector<float> rp = p, rm = m, rv = v;
      const int64_t step = 5;
      optim::adam_update(p.data(), g.data(), m.data(), v.data(), n, step, o);
      const float step_size = float(o.lr / (1.0 - std::pow(o.beta1, double(step))));
      const float bc2 = float(std::sqrt(1.0 - std::pow(o.beta2, double(step))));
      const float decay = float(1.0 - o.lr * o.weight_decay);
      for (int64_t i = 0; i < n; ++i) {
        float grad = g[i];
        if (o.weight_decay != 0.0) {
          if (o.decoupled_weight_decay) rp[i] = rp[i] * decay;
          else grad = std::fma(float(o.weight_decay), rp[i], grad);
        }
        rm[i] = std::fma(rm[i], float(o.beta1), float(1.0 - o.beta1) * grad);
        rv[i] = std::fma(rv[i], float(o.beta2), (float(1.0 - o.beta2) * grad) * grad);
        const float denom = std::sqrt(rv[i]) / bc2 + float(o.eps);
        rp[i] = std::fma(-(rm[i] / denom), step_size, rp[i]);
      }
      ASSERT_EQ(p, rp) << "n " << n << " decoupled " << o.decoupled_weight_decay;
      ASSERT_EQ(m, rm) << "n " << n;
      ASSERT_EQ(v, rv) << "n " << n;
    }
}
