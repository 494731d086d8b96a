#pragma once
// nn::ResNet18: torchvision's resnet18 topology and state_dict names, for x (N,3,H,W) of any size
// the strides allow (H, W >= 32 gives a layer-4 map of at least 1x1; 216x288 gives 7x9):
//   conv1 (7x7/2, 3->64, no bias), bn1, ReLU, MaxPool(3,2,1),
//   layer1..layer4: 2 BasicBlocks each (64, 128, 256, 512 channels; stride 2 in the first block
//   of layers 2-4), block = relu(bn2(conv2(relu(bn1(conv1(x))))) + identity), where identity is
//   downsample = Sequential(conv1x1 stride 2 "downsample.0", norm "downsample.1") when the shape
//   changes. Names: conv1.weight, bn1.{weight,bias,running_mean,running_var,num_batches_tracked},
//   layer1.0.conv1.weight, ..., layer2.0.downsample.0.weight, layer2.0.downsample.1.weight, ...
// Norm: BatchNorm2d (torchvision; imports ImageNet weights) or GroupNorm(C/16 groups, C) in every
//   place a BatchNorm2d sits, with the same names minus the running statistics (Diffusion Policy).
// Head (what forward returns):
//   Classifier     -> (N, num_classes): global average pool, fc = Linear(512, num_classes).
//   GlobalAvgPool  -> (N, 512): torchvision's model with fc = Identity.
//   SpatialSoftmax -> (N, feature_dim): Diffusion Policy's hybrid encoder (robomimic ResNet18Conv +
//     SpatialSoftmax): pool.nets = Conv2d(512, num_keypoints, 1x1, bias) on the layer-4 map,
//     softmax over H*W per keypoint, expected (x, y) in [-1,1] (x along the width), flattened
//     [x0,y0,x1,y1,...] (N, 2K), proj = Linear(2K, feature_dim), then ReLU (robomimic's
//     feature_activation) unless feature_relu = false; keypoint_temperature T divides the
//     logits before the softmax (robomimic's temperature, default 1). Names: pool.nets.{weight,bias},
//     proj.{weight,bias}.
// Initialisation as torchvision: backbone convs kaiming_normal(fan_out, relu) = N(0, 2/fan_out),
//   norm weight 1 / bias 0; fc, pool.nets and proj keep PyTorch's layer defaults (nn/conv.h,
//   nn/linear.h). All draws come from the given Generator in registration order.
// Errors (ipress::Error): bad options; input not (N,3,H,W); load_state_dict with BatchNorm
//   statistics into a GroupNorm model (says so), or any strict mismatch (nn/module.h).
#include <cstdint>
#include <memory>
#include <string>

#include "ipress/base/rng.h"
#include "ipress/nn/conv.h"
#include "ipress/nn/linear.h"
#include "ipress/nn/module.h"
#include "ipress/nn/sequential.h"

namespace ipress::nn {

enum class ResNetNorm { BatchNorm, GroupNorm };
enum class ResNetHead { Classifier, GlobalAvgPool, SpatialSoftmax };

struct ResNet18Options {
  ResNetNorm norm = ResNetNorm::BatchNorm;
  ResNetHead head = ResNetHead::Classifier;
  int64_t num_classes = 1000;  // Classifier head
  int64_t num_keypoints = 32;  // SpatialSoftmax head
  int64_t feature_dim = 64;    // SpatialSoftmax head: proj output
  bool feature_relu = true;    // SpatialSoftmax head: ReLU after proj
  /// SpatialSoftmax head: softmax(logits / T) over H*W (robomimic's temperature; 1 = its default).
  double keypoint_temperature = 1.0;

  /// Output features per image of this head (num_classes, 512 or feature_dim).
  int64_t output_dim() const;
  /// Compact JSON ({"norm":"group","head":"spatial_softmax",...}) for checkpoints' model_config.
  std::string to_json() const;
};

/// Parses "batch"/"bn" | "group"/"gn" and "classifier" | "avgpool" | "spatial_softmax";
/// unknown names throw listing the known ones.
ResNetNorm parse_resnet_norm(const std::string& name);
ResNetHead parse_resnet_head(const std::string& name);

/// torchvision BasicBlock (expansion 1). Children conv1, bn1, conv2, bn2[, downsample].
class BasicBlock : public UnaryModule {
 public:
  BasicBlock(int64_t in_channels, int64_t out_channels, int64_t stride, ResNetNorm norm,
             Generator& gen);
  std::string type_name() const override { return "BasicBlock"; }
  Tensor forward(const Tensor& x) override;

  std::shared_ptr<Conv2d> conv1, conv2;
  std::shared_ptr<UnaryModule> bn1, bn2;
  std::shared_ptr<Sequential> downsample;  // null when the identity is used as is
};

class ResNet18 : public UnaryModule {
 public:
  explicit ResNet18(const ResNet18Options& options, Generator& gen);
  std::string type_name() const override { return "ResNet18"; }

  /// x (N,3,H,W) -> (N, options().output_dim()).
  Tensor forward(const Tensor& x) override;
  /// The layer-4 feature map (N,512,ceil(H/32),ceil(W/32)) (all heads share it).
  Tensor features(const Tensor& x);

  /// Module::load_state_dict, but a GroupNorm model refuses a state dict holding BatchNorm
  /// statistics (running_mean/running_var/num_batches_tracked) with a message saying so.
  LoadResult load_state_dict(const NamedTensors& state, bool strict = true);

  const ResNet18Options& options() const { return options_; }

  std::shared_ptr<Conv2d> conv1;
  std::shared_ptr<UnaryModule> bn1;
  std::shared_ptr<Sequential> layer1, layer2, layer3, layer4;
  std::shared_ptr<Linear> fc;            // Classifier head
  std::shared_ptr<Conv2d> keypoints;     // SpatialSoftmax head ("pool.nets")
  std::shared_ptr<Linear> proj;          // SpatialSoftmax head

 private:
  ResNet18Options options_;
};

/// Reads a safetensors file with torchvision's names (integer num_batches_tracked is widened)
/// and loads it strictly into `model` (ResNet18::load_state_dict). Errors name the file.
void load_resnet18_safetensors(ResNet18& model, const std::string& path);

}  // namespace ipress::nn
