// Cosine schedule with linear warm-up = diffusers get_cosine_schedule_with_warmup (closed forms).
#include "ipress/optim/schedule.h"

#include <gtest/gtest.h>

#include <cmath>

#include "ipress/base/error.h"

using namespace ipress::optim;

TEST(CosineWarmup, ClosedFormValues) {
  const CosineWarmupSchedule s(1e-4, 500, 10500);
  EXPECT_DOUBLE_EQ(s.lr(0), 0.0);
  EXPECT_DOUBLE_EQ(s.lr(1), 1e-4 / 500);
  EXPECT_DOUBLE_EQ(s.lr(250), 0.5e-4);
  EXPECT_DOUBLE_EQ(s.lr(500), 1e-4);                         // end of warm-up: full rate
  EXPECT_NEAR(s.lr(500 + 2500), 1e-4 * 0.5 * (1 + std::cos(M_PI * 0.25)), 1e-16);
  EXPECT_NEAR(s.lr(5500), 0.5e-4, 1e-16);                    // half way: cos(pi/2) = 0
  EXPECT_NEAR(s.lr(10500), 0.0, 1e-16);                      // end
  // Monotone decay after the warm-up.
  for (int64_t k = 501; k <= 10500; k += 97) EXPECT_LE(s.lr(k), s.lr(k - 1)) << k;
}

TEST(CosineWarmup, EdgeCasesAsDiffusers) {
  EXPECT_DOUBLE_EQ(cosine_warmup_factor(0, 0, 100), 1.0);     // no warm-up starts at full rate
  EXPECT_DOUBLE_EQ(cosine_warmup_factor(5, 10, 10), 0.5);     // total == warmup: max(1, 0) guard
  EXPECT_DOUBLE_EQ(cosine_warmup_factor(10, 10, 10), 1.0);
  // diffusers does not clamp progress: past the end the factor rises again (cos(1.5 pi) = 0).
  EXPECT_NEAR(cosine_warmup_factor(150, 0, 100), 0.5, 1e-12);
  EXPECT_NEAR(cosine_warmup_factor(50, 0, 100, 1.0), 0.0, 1e-12);   // num_cycles 1: cos(pi) at p = 0.5
  EXPECT_NEAR(cosine_warmup_factor(100, 0, 100, 1.0), 1.0, 1e-12);  // and back up at the end
}

TEST(CosineWarmup, RejectsBadArguments) {
  EXPECT_THROW(CosineWarmupSchedule(-1.0, 0, 10), ipress::Error);
  EXPECT_THROW(CosineWarmupSchedule(1.0, 20, 10), ipress::Error);
  EXPECT_THROW(CosineWarmupSchedule(1.0, -1, 10), ipress::Error);
}
