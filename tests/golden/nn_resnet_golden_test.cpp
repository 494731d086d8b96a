// nn::ResNet18 against torchvision 0.14's resnet18 (fixtures from scripts/golden/models_resnet.py):
// BatchNorm in eval and train mode with the classifier head, GroupNorm with the global-average-pool
// and the SpatialSoftmax heads, batch 2 at 3x64x80. The weights are not stored: golden::closed_form (tests/support/golden.h)
// is the same generator as the script's, driven by the fixture's "spec" metadata. The reference is
// computed in float64; we run in float32.
// Tolerances: forward |ours - ref| <= 1e-5 + 1e-4 |ref|; train-mode running statistics the same;
// gradients of sum(y * gy) (sampled elements of x and of 6-9 parameters, indices in the fixture)
// |ours - ref| <= 1e-4 |ref| + 1e-4 max|ref of that tensor| (float32 accumulation over 20 layers
// and a batch-norm backward leaves relative noise around tiny elements).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <nlohmann/json.hpp>

#include "ipress/base/rng.h"
#include "ipress/core/ops.h"
#include "ipress/nn/resnet.h"
#include "support/golden.h"

using namespace ipress;
using golden::all_close;
using golden::tensor;

namespace {

using golden::closed_form;

struct Case {
  io::SafetensorsFile file;
  nlohmann::json spec;
  std::string name;
  Tensor spec_tensor(const std::string& key, const Shape& shape) const {
    return closed_form(key, shape, spec.at(key)[0].get<double>(), spec.at(key)[1].get<double>());
  }
};

Case load_case(const std::string& name) {
  Case c{golden::load_fixture("resnet_" + name + ".safetensors"), {}, name};
  c.spec = nlohmann::json::parse(c.file.metadata.at("spec"));
  return c;
}

::testing::AssertionResult grad_close(const Tensor& grad, const Case& c, const std::string& key) {
  if (!grad.defined()) return ::testing::AssertionFailure() << key << ": no gradient";
  const auto idx = c.file.get_i64(c.name + ".grad." + key + ".index");
  const auto ref = c.file.get_f32(c.name + ".grad." + key).values;
  double ref_max = 0;
  for (float r : ref) ref_max = std::max(ref_max, double(std::fabs(r)));
  const float* g = grad.data();
  for (size_t i = 0; i < idx.size(); ++i) {
    const double err = std::fabs(double(g[idx[i]]) - ref[i]);
    if (!(err <= 1e-4 * std::fabs(ref[i]) + 1e-4 * ref_max))
      return ::testing::AssertionFailure() << key << "[" << idx[i] << "]: " << g[idx[i]] << " vs "
                                           << ref[i] << " (max |ref| " << ref_max << ")";
  }
  return ::testing::AssertionSuccess();
}

void run_case(const std::string& name, nn::ResNet18Options options) {
  const Case c = load_case(name);
  const bool train = c.file.metadata.at("train") == "1";
  options.num_classes = 10;
  Generator gen(1);
  nn::ResNet18 model(options, gen);

  // Same names in the same order as torchvision's state_dict.
  const auto names = nlohmann::json::parse(c.file.metadata.at("names")).get<std::vector<std::string>>();
  const nn::NamedTensors ours = model.state_dict();
  ASSERT_EQ(ours.size(), names.size());
  for (size_t i = 0; i < names.size(); ++i) ASSERT_EQ(ours[i].first, names[i]) << i;

  nn::NamedTensors state;
  for (const auto& kv : ours)
    state.emplace_back(kv.first, c.spec.contains(kv.first) ? c.spec_tensor(kv.first, kv.second.shape())
                                                           : zeros(kv.second.shape()));
  model.load_state_dict(state);
  model.train(train);

  const Tensor y_ref = tensor(c.file, name + ".y");
  Tensor x = c.spec_tensor("x", {2, 3, 64, 80}).set_requires_grad();
  Tensor y = model.forward(x);
  EXPECT_TRUE(all_close(y, y_ref, 1e-4, 1e-5)) << name << " forward";
  sum(mul(y, c.spec_tensor("gy", y.shape()))).backward();

  EXPECT_TRUE(grad_close(x.grad(), c, "x")) << name;
  int checked = 0;
  for (const auto& kv : model.named_parameters()) {
    if (!c.file.contains(name + ".grad." + kv.first)) continue;
    EXPECT_TRUE(grad_close(kv.second.grad(), c, kv.first)) << name;
    ++checked;
  }
  EXPECT_GE(checked, 6) << name;

  if (train && options.norm == nn::ResNetNorm::BatchNorm) {
    const nn::NamedTensors buffers = model.named_buffers();
    int stats = 0;
    for (const auto& kv : buffers) {
      if (c.file.contains(name + "." + kv.first)) {
        EXPECT_TRUE(all_close(kv.second, tensor(c.file, name + "." + kv.first), 1e-4, 1e-5)) << kv.first;
        ++stats;
      } else if (kv.first.find("num_batches_tracked") != std::string::npos) {
        EXPECT_EQ(kv.second.item(), 1.f) << kv.first;
      }
    }
    EXPECT_EQ(stats, 6);
  }
}

}  // namespace

TEST(GoldenResNet18, BatchNormEvalClassifier) {
  run_case("bn_eval_classifier", {nn::ResNetNorm::BatchNorm, nn::ResNetHead::Classifier});
}

TEST(GoldenResNet18, BatchNormTrainClassifier) {
  run_case("bn_train_classifier", {nn::ResNetNorm::BatchNorm, nn::ResNetHead::Classifier});
}

TEST(GoldenResNet18, GroupNormGlobalAvgPool) {
  run_case("gn_avgpool", {nn::ResNetNorm::GroupNorm, nn::ResNetHead::GlobalAvgPool});
}

TEST(GoldenResNet18, GroupNormSpatialSoftmax) {
  run_case("gn_spatial_softmax", {nn::ResNetNorm::GroupNorm, nn::ResNetHead::SpatialSoftmax});
}
