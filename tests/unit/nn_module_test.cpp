// nn::Module: PyTorch state_dict names and order, strict/non-strict loading with one message
// naming every bad key, train/eval propagation, zero_grad, registration misuse, seeding.
#include "ipress/nn/module.h"

#include <gtest/gtest.h>

#include <cmath>

#include "ipress/base/error.h"
#include "ipress/base/rng.h"
#include "ipress/core/ops.h"
#include "ipress/nn/activation.h"
#include "ipress/nn/attention.h"
#include "ipress/nn/conv.h"
#include "ipress/nn/linear.h"
#include "ipress/nn/norm.h"
#include "ipress/nn/pool.h"
#include "ipress/nn/sequential.h"

using namespace ipress;

namespace {

std::vector<std::string> keys(const nn::NamedTensors& t) {
  std::vector<std::string> out;
  for (const auto& kv : t) out.push_back(kv.first);
  return out;
}

// A torchvision-like block and net, to check dotted names.
class Block : public nn::UnaryModule {
 public:
  explicit Block(Generator& gen) {
    conv1 = register_module("conv1", std::make_shared<nn::Conv2d>(nn::Conv2dOptions{2, 2, {3, 3}, {1, 1}, {1, 1}, {1, 1}, false}, gen));
    bn1 = register_module("bn1", std::make_shared<nn::BatchNorm2d>(2));
  }
  Tensor forward(const Tensor& x) override { return relu(bn1->forward(conv1->forward(x))); }
  std::shared_ptr<nn::Conv2d> conv1;
  std::shared_ptr<nn::BatchNorm2d> bn1;
};

class Net : public nn::Module {
 public:
  explicit Net(Generator& gen) {
    scale = register_parameter("scale", ones({1}));
    layer1 = register_module("layer1", std::make_shared<nn::Sequential>());
    layer1->push_back(std::make_shared<Block>(gen));
    layer1->push_back(std::make_shared<Block>(gen));
    fc = register_module("fc", std::make_shared<nn::Linear>(2, 3, gen));
  }
  std::string type_name() const override { return "Net"; }
  // Exposed for the misuse tests.
  void add_param(const std::string& name) { register_parameter(name, zeros({1})); }
  Tensor scale;
  std::shared_ptr<nn::Sequential> layer1;
  std::shared_ptr<nn::Linear> fc;
};

}  // namespace

TEST(Module, StateDictNamesAndOrderMatchPyTorch) {
  Generator gen(1);
  Net net(gen);
  const std::vector<std::string> params = {
      "scale", "layer1.0.conv1.weight", "layer1.0.bn1.weight", "layer1.0.bn1.bias",
      "layer1.1.conv1.weight", "layer1.1.bn1.weight", "layer1.1.bn1.bias", "fc.weight", "fc.bias"};
  EXPECT_EQ(keys(net.named_parameters()), params);
  EXPECT_EQ(keys(net.named_buffers()),
            (std::vector<std::string>{"layer1.0.bn1.running_mean", "layer1.0.bn1.running_var",
                                      "layer1.0.bn1.num_batches_tracked", "layer1.1.bn1.running_mean",
                                      "layer1.1.bn1.running_var", "layer1.1.bn1.num_batches_tracked"}));
  // torch: per module parameters, then buffers, then children.
  EXPECT_EQ(keys(net.state_dict()),
            (std::vector<std::string>{
                "scale", "layer1.0.conv1.weight", "layer1.0.bn1.weight", "layer1.0.bn1.bias",
                "layer1.0.bn1.running_mean", "layer1.0.bn1.running_var", "layer1.0.bn1.num_batches_tracked",
                "layer1.1.conv1.weight", "layer1.1.bn1.weight", "layer1.1.bn1.bias", "layer1.1.bn1.running_mean",
                "layer1.1.bn1.running_var", "layer1.1.bn1.num_batches_tracked", "fc.weight", "fc.bias"}));
  EXPECT_EQ(net.num_parameters(), 1 + 2 * (2 * 2 * 9 + 2 + 2) + 6 + 3);
  for (const Tensor& p : net.parameters()) EXPECT_TRUE(p.requires_grad());
  for (const auto& b : net.named_buffers()) EXPECT_FALSE(b.second.requires_grad()) << b.first;
  // Registered tensors are the layer's members (shared storage).
  EXPECT_TRUE(net.named_parameters()[7].second.is_same(net.fc->weight));
}

TEST(Module, SequentialAndAttentionNames) {
  Generator gen(2);
  nn::Sequential seq{std::make_shared<nn::Linear>(3, 4, gen), std::make_shared<nn::ReLU>(),
                     std::make_shared<nn::Linear>(4, 2, gen)};
  EXPECT_EQ(keys(seq.named_parameters()), (std::vector<std::string>{"0.weight", "0.bias", "2.weight", "2.bias"}));
  EXPECT_EQ(seq.size(), 3u);
  EXPECT_THROW(seq[3], Error);
  nn::MultiheadAttention mha({8, 2}, gen);
  EXPECT_EQ(keys(mha.named_parameters()),
            (std::vector<std::string>{"in_proj_weight", "in_proj_bias", "out_proj.weight", "out_proj.bias"}));
  nn::BatchNorm2d no_affine({4, 1e-5f, 0.1f, false, false});
  EXPECT_TRUE(no_affine.state_dict().empty());
  nn::Linear no_bias({3, 2, false}, gen);
  EXPECT_EQ(keys(no_bias.state_dict()), (std::vector<std::string>{"weight"}));
}

TEST(Module, LoadStateDictCopiesInPlace) {
  Generator g1(1), g2(2);
  Net a(g1), b(g2);
  const Tensor fc_weight_handle = b.fc->weight;
  b.load_state_dict(a.state_dict());
  for (size_t i = 0; i < a.state_dict().size(); ++i)
    EXPECT_EQ(a.state_dict()[i].second.to_vector(), b.state_dict()[i].second.to_vector());
  EXPECT_TRUE(b.fc->weight.is_same(fc_weight_handle));
  EXPECT_FALSE(b.fc->weight.shares_storage(a.fc->weight));
}

TEST(Module, StrictLoadReportsEveryBadKeyInOneMessage) {
  Generator gen(1);
  Net net(gen);
  nn::NamedTensors state = net.state_dict();
  state.erase(state.begin() + 1);                        // missing layer1.0.conv1.weight
  state.emplace_back("fc.extra", zeros({2}));            // unexpected
  for (auto& kv : state)
    if (kv.first == "fc.bias") kv.second = zeros({4});  // mis-shaped (expected (3))
  try {
    net.load_state_dict(state);
    FAIL() << "expected an error";
  } catch (const Error& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("missing 1 [layer1.0.conv1.weight]"), std::string::npos) << msg;
    EXPECT_NE(msg.find("unexpected 1 [fc.extra]"), std::string::npos) << msg;
    EXPECT_NE(msg.find("fc.bias (expected (3), got (4))"), std::string::npos) << msg;
    EXPECT_NE(msg.find("Net"), std::string::npos) << msg;
  }
  // Non-strict: missing/unexpected are returned, but a wrong shape still throws.
  EXPECT_THROW(net.load_state_dict(state, false), Error);
  for (auto& kv : state)
    if (kv.first == "fc.bias") kv.second = full({3}, 7.f);
  const nn::LoadResult r = net.load_state_dict(state, false);
  EXPECT_EQ(r.missing_keys, (std::vector<std::string>{"layer1.0.conv1.weight"}));
  EXPECT_EQ(r.unexpected_keys, (std::vector<std::string>{"fc.extra"}));
  EXPECT_EQ(net.fc->bias.to_vector(), (std::vector<float>{7.f, 7.f, 7.f}));
}

TEST(Module, TrainEvalPropagatesAndZeroGrad) {
  Generator gen(3);
  Net net(gen);
  EXPECT_TRUE(net.is_training());
  net.eval();
  EXPECT_FALSE(net.layer1->is_training());
  EXPECT_FALSE(static_cast<Block&>((*net.layer1)[1]).bn1->is_training());
  net.train();
  EXPECT_TRUE(static_cast<Block&>((*net.layer1)[0]).bn1->is_training());

  Tensor x = randn({2, 2, 4, 4}, gen);
  Tensor y = net.fc->forward(mean(net.layer1->forward(x), {2, 3}));
  sum(y).backward();
  EXPECT_TRUE(net.fc->weight.grad().defined());
  EXPECT_TRUE(static_cast<Block&>((*net.layer1)[0]).conv1->weight.grad().defined());
  net.zero_grad();
  for (const auto& p : net.named_parameters()) EXPECT_FALSE(p.second.grad().defined()) << p.first;
}

TEST(Module, RegistrationMisuseThrows) {
  Generator gen(1);
  Net net(gen);
  EXPECT_THROW(net.add_param("scale"), Error);  // duplicate
  EXPECT_THROW(net.add_param("fc"), Error);     // clashes with a child
  EXPECT_THROW(net.add_param("a.b"), Error);    // dotted
  EXPECT_THROW(net.add_param(""), Error);
}

TEST(Module, SameSeedSameWeights) {
  Generator g1(9), g2(9), g3(10);
  Net a(g1), b(g2), c(g3);
  EXPECT_EQ(a.fc->weight.to_vector(), b.fc->weight.to_vector());
  EXPECT_NE(a.fc->weight.to_vector(), c.fc->weight.to_vector());
}

TEST(Module, LayersRejectBadOptionsAndInputs) {
  Generator gen(1);
  EXPECT_THROW(nn::Linear(0, 3, gen), Error);
  EXPECT_THROW(nn::Conv2d({3, 4, {0, 3}}, gen), Error);
  EXPECT_THROW(nn::GroupNorm(4, 6), Error);
  EXPECT_THROW(nn::MultiheadAttention({10, 3}, gen), Error);
  EXPECT_THROW(nn::Dropout(1.0f), Error);
  nn::BatchNorm2d bn(3);
  EXPECT_THROW(bn.forward(zeros({2, 4, 3, 3})), Error);
  nn::LayerNorm ln(8);
  EXPECT_THROW(ln.forward(zeros({2, 7})), Error);
  nn::MultiheadAttention mha({8, 2}, gen);
  EXPECT_THROW(mha.forward(zeros({2, 5, 6})), Error);
}

TEST(Module, BatchNormEvalUsesRunningStatsAndDropoutOnlyInTraining) {
  nn::BatchNorm2d bn(2);
  bn.eval();
  // running mean 0, var 1, weight 1, bias 0: y = x / sqrt(1 + eps).
  Tensor x = full({1, 2, 2, 2}, 3.f);
  for (float v : bn.forward(x).to_vector()) EXPECT_NEAR(v, 3.f / std::sqrt(1.f + 1e-5f), 1e-6);
  EXPECT_EQ(bn.num_batches_tracked.item(), 0.f);

  nn::Dropout drop(0.5f, 7);
  Tensor ones_in = ones({1000});
  const std::vector<float> train_out = drop.forward(ones_in).to_vector();
  int zeros_count = 0;
  for (float v : train_out) {
    EXPECT_TRUE(v == 0.f || v == 2.f);
    zeros_count += v == 0.f;
  }
  EXPECT_GT(zeros_count, 400);
  EXPECT_LT(zeros_count, 600);
  drop.eval();
  EXPECT_EQ(drop.forward(ones_in).to_vector(), ones_in.to_vector());
}

TEST(Module, ModuleListNamesAndFreezing) {
  Generator gen(4);
  nn::ModuleList blocks;
  blocks.push_back(std::make_shared<nn::Linear>(2, 2, gen));
  blocks.push_back(std::make_shared<nn::LayerNorm>(2));
  EXPECT_EQ(keys(blocks.named_parameters()),
            (std::vector<std::string>{"0.weight", "0.bias", "1.weight", "1.bias"}));
  EXPECT_EQ(blocks.at<nn::Linear>(0).options().in_features, 2);
  EXPECT_THROW(blocks.at(2), Error);
  blocks.requires_grad_(false);
  for (const Tensor& p : blocks.parameters()) EXPECT_FALSE(p.requires_grad());
  Tensor y = blocks.at<nn::Linear>(0).forward(ones({1, 2}));
  EXPECT_FALSE(y.requires_grad());
  blocks.requires_grad_(true);
  EXPECT_TRUE(blocks.at<nn::Linear>(0).weight.requires_grad());
}

TEST(Module, PoolingModulesClosedForms) {
  // x (1,1,4,4) = 0..15 row-major.
  Tensor x = reshape(arange(16), {1, 1, 4, 4});
  EXPECT_EQ(nn::MaxPool2d(2).forward(x).to_vector(), (std::vector<float>{5, 7, 13, 15}));
  EXPECT_EQ(nn::AvgPool2d(2).forward(x).to_vector(), (std::vector<float>{2.5f, 4.5f, 10.5f, 12.5f}));
  // torchvision's stem pool: kernel 3, stride 2, padding 1 -> 2x2 maxima of the clipped windows.
  EXPECT_EQ(nn::MaxPool2d(3, 2, 1).forward(x).to_vector(), (std::vector<float>{5, 7, 13, 15}));
  Tensor g = nn::GlobalAvgPool2d().forward(x);
  EXPECT_EQ(g.shape(), Shape({1, 1, 1, 1}));
  EXPECT_FLOAT_EQ(g.item(), 7.5f);
  EXPECT_TRUE(nn::MaxPool2d(2).state_dict().empty());
}
