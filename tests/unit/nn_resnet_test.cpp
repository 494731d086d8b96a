// nn::ResNet18 on its own terms: torchvision's parameter counts and names, output shapes at several
// input sizes, torchvision's initialisation statistics, strict loading from safetensors (and the
// GroupNorm model refusing BatchNorm weights), input checks, determinism.
// (Numerical agreement with torchvision: tests/golden/nn_resnet_golden_test.cpp.)
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <set>
#include <string>

#include "ipress/base/error.h"
#include "ipress/base/rng.h"
#include "ipress/core/autograd.h"
#include "ipress/core/ops.h"
#include "ipress/io/safetensors.h"
#include "ipress/nn/resnet.h"

#include "support/error_of.h"

using namespace ipress;
using ipress::testing::error_of;
using nn::ResNetHead;
using nn::ResNetNorm;

namespace {

std::set<std::string> keys(const nn::Module& m) {
  std::set<std::string> out;
  for (const auto& kv : m.state_dict()) out.insert(kv.first);
  return out;
}

}  // namespace

TEST(ResNet18, ParameterCountsMatchTorchvision) {
  Generator gen(0);
  // torchvision.models.resnet18(): 11,689,512 parameters; without fc 11,176,512.
  EXPECT_EQ(nn::ResNet18({ResNetNorm::BatchNorm, ResNetHead::Classifier}, gen).num_parameters(), 11689512);
  EXPECT_EQ(nn::ResNet18({ResNetNorm::BatchNorm, ResNetHead::GlobalAvgPool}, gen).num_parameters(), 11176512);
  // GroupNorm has the same affine parameters; + pool.nets (512*32 + 32) + proj (64*64 + 64).
  EXPECT_EQ(nn::ResNet18({ResNetNorm::GroupNorm, ResNetHead::SpatialSoftmax}, gen).num_parameters(),
            11176512 + 16416 + 4160);
}

TEST(ResNet18, TorchvisionNames) {
  Generator gen(0);
  nn::ResNet18 bn({ResNetNorm::BatchNorm, ResNetHead::Classifier}, gen);
  const auto k = keys(bn);
  // 62 parameters + 20 BatchNorms x 3 buffers = 122 state_dict entries, as torchvision.
  EXPECT_EQ(k.size(), 122u);
  for (const char* name : {"conv1.weight", "bn1.running_mean", "bn1.num_batches_tracked",
                           "layer1.0.conv1.weight", "layer1.1.bn2.bias", "layer2.0.downsample.0.weight",
                           "layer2.0.downsample.1.running_var", "layer4.1.conv2.weight", "fc.weight",
                           "fc.bias"})
    EXPECT_TRUE(k.count(name)) << name;
  EXPECT_FALSE(k.count("layer1.0.downsample.0.weight"));
  EXPECT_FALSE(k.count("conv1.bias"));

  nn::ResNet18 gn({ResNetNorm::GroupNorm, ResNetHead::SpatialSoftmax}, gen);
  const auto g = keys(gn);
  EXPECT_EQ(g.size(), 62u - 2 + 4);  // no fc; pool.nets.{weight,bias}, proj.{weight,bias}
  for (const char* name : {"bn1.weight", "layer3.0.downsample.1.bias", "pool.nets.weight", "pool.nets.bias",
                           "proj.weight", "proj.bias"})
    EXPECT_TRUE(g.count(name)) << name;
  EXPECT_FALSE(g.count("bn1.running_mean"));
}

TEST(ResNet18, OutputShapesAtSeveralInputSizes) {
  Generator gen(0);
  nn::ResNet18 cls({ResNetNorm::BatchNorm, ResNetHead::Classifier, 7}, gen);
  nn::ResNet18 avg({ResNetNorm::BatchNorm, ResNetHead::GlobalAvgPool}, gen);
  nn::ResNet18 dp({ResNetNorm::GroupNorm, ResNetHead::SpatialSoftmax}, gen);
  cls.eval();
  avg.eval();
  dp.eval();
  NoGradGuard no_grad;
  struct Size {
    int64_t h, w, fh, fw;
  };
  for (const Size s : {Size{120, 160, 4, 5}, Size{216, 288, 7, 9}, Size{240, 320, 8, 10}, Size{64, 80, 2, 3}}) {
    const Tensor x = randn({1, 3, s.h, s.w}, gen);
    EXPECT_EQ(dp.features(x).shape(), Shape({1, 512, s.fh, s.fw})) << s.h << "x" << s.w;
    EXPECT_EQ(cls.forward(x).shape(), Shape({1, 7}));
    EXPECT_EQ(avg.forward(x).shape(), Shape({1, 512}));
    const Tensor y = dp.forward(x);
    ASSERT_EQ(y.shape(), Shape({1, 64}));
    for (float v : y.to_vector()) EXPECT_GE(v, 0.f);  // ReLU after proj
  }
  EXPECT_EQ(dp.options().output_dim(), 64);
  EXPECT_EQ(cls.options().output_dim(), 7);
}

TEST(ResNet18, TorchvisionInitialisation) {
  Generator gen(3);
  nn::ResNet18 m({ResNetNorm::BatchNorm, ResNetHead::Classifier}, gen);
  // kaiming_normal(fan_out): layer4.1.conv2.weight (512,512,3,3), fan_out 4608, 2.36 M draws:
  // the sample std is within 0.5% of sqrt(2/4608) and the mean within 5 standard errors of 0.
  const std::vector<float> w = static_cast<nn::BasicBlock&>((*m.layer4)[1]).conv2->weight.to_vector();
  ASSERT_EQ(w.size(), 512u * 512 * 9);
  double s = 0, s2 = 0;
  for (float v : w) s += v, s2 += double(v) * v;
  const double mean = s / w.size(), sd = std::sqrt(s2 / w.size() - mean * mean);
  const double expected = std::sqrt(2.0 / 4608);
  EXPECT_NEAR(sd, expected, 0.005 * expected);
  EXPECT_LT(std::fabs(mean), 5 * expected / std::sqrt(double(w.size())));
  for (const auto& kv : m.state_dict()) {
    const std::string& k = kv.first;
    if (k.rfind("fc.", 0) == 0) continue;
    const auto ends = [&](const std::string& s) { return k.size() > s.size() && k.compare(k.size() - s.size(), s.size(), s) == 0; };
    const bool norm = kv.second.ndim() == 1 || kv.second.ndim() == 0;
    if (!norm) continue;
    const float want = ends(".weight") || ends(".running_var") ? 1.f : 0.f;
    for (float v : kv.second.to_vector()) ASSERT_EQ(v, want) << k;
  }
}

TEST(ResNet18, LoadsSafetensorsStrictlyAndGroupNormRefusesBatchNormWeights) {
  Generator gen(1);
  nn::ResNet18 src({ResNetNorm::BatchNorm, ResNetHead::Classifier}, gen);
  io::SafetensorsFile file;
  for (const auto& kv : src.state_dict()) {
    const std::vector<int64_t> shape = kv.second.shape().vec();
    if (kv.first.find("num_batches_tracked") != std::string::npos)
      file.add_i64(kv.first, shape, {5});  // PyTorch stores it as int64
    else
      file.add_f32(kv.first, shape, kv.second.to_vector());
  }
  const std::string path = ::testing::TempDir() + "resnet18_bn.safetensors";
  io::write_safetensors(path, file);

  Generator other(2);
  nn::ResNet18 dst({ResNetNorm::BatchNorm, ResNetHead::Classifier}, other);
  nn::load_resnet18_safetensors(dst, path);
  const auto a = src.state_dict(), b = dst.state_dict();
  ASSERT_EQ(a.size(), b.size());
  for (size_t i = 0; i < a.size(); ++i) {
    if (a[i].first.find("num_batches_tracked") != std::string::npos) {
      EXPECT_EQ(b[i].second.item(), 5.f);
      continue;
    }
    EXPECT_EQ(a[i].second.to_vector(), b[i].second.to_vector()) << a[i].first;
  }

  nn::ResNet18 gn({ResNetNorm::GroupNorm, ResNetHead::Classifier}, other);
  const std::string msg = error_of([&] { nn::load_resnet18_safetensors(gn, path); });
  EXPECT_NE(msg.find("BatchNorm"), std::string::npos) << msg;
  EXPECT_NE(msg.find("GroupNorm"), std::string::npos) << msg;
  EXPECT_NE(msg.find(path), std::string::npos) << msg;

  // A classifier file into the avgpool model: strict load names the unexpected fc keys.
  nn::ResNet18 avg({ResNetNorm::BatchNorm, ResNetHead::GlobalAvgPool}, other);
  const std::string msg2 = error_of([&] { nn::load_resnet18_safetensors(avg, path); });
  EXPECT_NE(msg2.find("fc.weight"), std::string::npos) << msg2;
  std::remove(path.c_str());
}

TEST(ResNet18, RejectsBadInputAndOptions) {
  Generator gen(0);
  nn::ResNet18 m({ResNetNorm::GroupNorm, ResNetHead::GlobalAvgPool}, gen);
  NoGradGuard no_grad;
  EXPECT_NE(error_of([&] { m.forward(zeros({1, 1, 64, 64})); }).find("(N,3,H,W)"), std::string::npos);
  EXPECT_NE(error_of([&] { m.forward(zeros({3, 64, 64})); }).find("(3,64,64)"), std::string::npos);
  EXPECT_THROW(nn::ResNet18({ResNetNorm::BatchNorm, ResNetHead::Classifier, 0}, gen), Error);
  EXPECT_THROW(nn::parse_resnet_head("fc"), Error);
  EXPECT_THROW(nn::parse_resnet_norm("layer"), Error);
  EXPECT_EQ(nn::parse_resnet_norm("gn"), ResNetNorm::GroupNorm);
  EXPECT_EQ(nn::parse_resnet_head("spatial_softmax"), ResNetHead::SpatialSoftmax);
}

TEST(ResNet18, SameSeedSameResult) {
  Generator g1(9), g2(9);
  nn::ResNet18 a({ResNetNorm::GroupNorm, ResNetHead::SpatialSoftmax}, g1);
  nn::ResNet18 b({ResNetNorm::GroupNorm, ResNetHead::SpatialSoftmax}, g2);
  Generator gx(4);
  const Tensor x = randn({1, 3, 64, 96}, gx);
  NoGradGuard no_grad;
  EXPECT_EQ(a.forward(x).to_vector(), b.forward(x).to_vector());
}
