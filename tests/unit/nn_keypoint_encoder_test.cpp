// nn/keypoint_encoder.h: the Diffusion Policy's small image encoders as an nn module: PyTorch-style
// parameter names and shapes, output size, finite-difference gradients through the whole stack
// (input and parameters), the temperature's effect, and bad construction arguments.
#include "ipress/nn/keypoint_encoder.h"

#include <gtest/gtest.h>

#include <map>

#include "ipress/base/error.h"
#include "ipress/core/ops.h"
#include "support/gradcheck.h"

using namespace ipress;

namespace {

std::vector<nn::KeypointConv> two_convs() { return {{4, 5, 2}, {8, 3, 2}}; }

}  // namespace

TEST(KeypointEncoder, NamesShapesAndOutput) {
  Generator gen(1);
  nn::ConvKeypointEncoder enc(two_convs(), 2, 6, 10, 1.0, gen);
  std::map<std::string, Shape> shapes;
  for (const auto& [name, t] : enc.named_parameters()) shapes[name] = t.shape();
  EXPECT_EQ(shapes.at("conv1.weight"), Shape({4, 3, 5, 5}));
  EXPECT_EQ(shapes.at("conv2.weight"), Shape({8, 4, 3, 3}));
  EXPECT_EQ(shapes.at("norm2.weight"), Shape({8}));
  EXPECT_EQ(shapes.at("keypoints.weight"), Shape({6, 8, 1, 1}));
  EXPECT_EQ(shapes.at("proj.weight"), Shape({10, 12}));
  EXPECT_EQ(shapes.size(), 12u);  // conv1/2, norm1/2, keypoints, proj: weight and bias each
  Generator xg(2);
  const Tensor y = enc.forward(randn({3, 3, 17, 23}, xg));
  EXPECT_EQ(y.shape(), Shape({3, 10}));
}

TEST(KeypointEncoder, GradientsMatchFiniteDifferences) {
  Generator gen(3);
  nn::ConvKeypointEncoder enc(two_convs(), 2, 4, 5, 0.5, gen);
  Generator xg(4);
  std::vector<Tensor> inputs = {randn({2, 3, 12, 14}, xg)};
  std::vector<std::string> names;
  for (auto& [name, p] : enc.named_parameters()) {
    inputs.push_back(p);
    names.push_back(name);
  }
  // the parameters are the module's own tensors: write the perturbed values into them
  auto f = [&](const std::vector<Tensor>& in) {
    size_t k = 1;
    for (auto& [name, p] : enc.named_parameters()) {
      if (p.data() != in[k].data()) std::copy(in[k].data(), in[k].data() + p.numel(), p.data());
      ++k;
    }
    return enc.forward(in[0]);
  };
  ipress::testing::GradcheckOptions o;
  o.samples = 8;
  o.atol = 2e-3;
  o.rtol = 2e-2;
  EXPECT_TRUE(ipress::testing::gradcheck(f, inputs, o));
}

TEST(KeypointEncoder, TemperatureSharpensTheKeypointsAndBadArgumentsThrow) {
  Generator g1(5), g2(5), xg(6);
  nn::ConvKeypointEncoder warm(two_convs(), 2, 4, 5, 1.0, g1), cold(two_convs(), 2, 4, 5, 0.1, g2);
  const Tensor x = randn({1, 3, 16, 16}, xg);
  EXPECT_NE(warm.forward(x).to_vector(), cold.forward(x).to_vector());  // same weights, other temperature
  Generator g(7);
  EXPECT_THROW(nn::ConvKeypointEncoder({}, 2, 4, 5, 1.0, g), Error);
  EXPECT_THROW(nn::ConvKeypointEncoder(two_convs(), 2, 4, 5, 0.0, g), Error);
  EXPECT_THROW(nn::ConvKeypointEncoder(two_convs(), 2, 0, 5, 1.0, g), Error);
}
