#include "ipress/nn/resnet.h"

#include <cmath>
#include <sstream>

#include "ipress/base/error.h"
#include "ipress/core/ops.h"
#include "ipress/io/checkpoint.h"
#include "ipress/io/safetensors.h"
#include "ipress/nn/init.h"
#include "ipress/nn/norm.h"

namespace ipress::nn {
namespace {

void require(bool ok, const std::string& msg) {
  if (!ok) throw Error("ResNet18: " + msg);
}

std::shared_ptr<UnaryModule> make_norm(ResNetNorm norm, int64_t channels) {
  if (norm == ResNetNorm::GroupNorm) return std::make_shared<GroupNorm>(channels / 16, channels);
  return std::make_shared<BatchNorm2d>(channels);
}

// torchvision: kaiming_normal_(mode="fan_out", nonlinearity="relu") -> N(0, 2 / fan_out).
std::shared_ptr<Conv2d> make_conv(int64_t in, int64_t out, int64_t k, int64_t stride, int64_t pad,
                                  Generator& gen) {
  auto conv = std::make_shared<Conv2d>(
      Conv2dOptions{in, out, {k, k}, {stride, stride}, {pad, pad}, {1, 1}, false}, gen);
  init::normal_(conv->weight, 0.0, std::sqrt(2.0 / double(init::fan_out(conv->weight))), gen);
  return conv;
}

// robomimic's SpatialSoftmax keeps its 1x1 conv as `nets`, hence the "pool.nets" names.
class KeypointPool : public Module {
 public:
  KeypointPool(int64_t in, int64_t keypoints, Generator& gen) {
    nets = register_module("nets", std::make_shared<Conv2d>(Conv2dOptions{in, keypoints}, gen));
  }
  std::string type_name() const override { return "SpatialSoftmax"; }
  std::shared_ptr<Conv2d> nets;
};

std::shared_ptr<Sequential> make_layer(int64_t in, int64_t out, int64_t stride, ResNetNorm norm,
                                       Generator& gen) {
  auto layer = std::make_shared<Sequential>();
  layer->push_back(std::make_shared<BasicBlock>(in, out, stride, norm, gen));
  layer->push_back(std::make_shared<BasicBlock>(out, out, 1, norm, gen));
  return layer;
}

}  // namespace

int64_t ResNet18Options::output_dim() const {
  switch (head) {
    case ResNetHead::Classifier: return num_classes;
    case ResNetHead::GlobalAvgPool: return 512;
    case ResNetHead::SpatialSoftmax: return feature_dim;
  }
  return 0;
}

std::string ResNet18Options::to_json() const {
  std::ostringstream s;
  s << "{\"norm\":\"" << (norm == ResNetNorm::GroupNorm ? "group" : "batch") << "\",\"head\":\""
    << (head == ResNetHead::Classifier      ? "classifier"
        : head == ResNetHead::GlobalAvgPool ? "avgpool"
                                            : "spatial_softmax")
    << "\",\"num_classes\":" << num_classes << ",\"num_keypoints\":" << num_keypoints
    << ",\"feature_dim\":" << feature_dim << ",\"feature_relu\":" << (feature_relu ? "true" : "false")
    << ",\"keypoint_temperature\":" << keypoint_temperature
    << "}";
  return s.str();
}

ResNetNorm parse_resnet_norm(const std::string& name) {
  if (name == "batch" || name == "bn") return ResNetNorm::BatchNorm;
  if (name == "group" || name == "gn") return ResNetNorm::GroupNorm;
  throw Error("ResNet18: unknown norm '" + name + "' (known: batch, bn, group, gn)");
}

ResNetHead parse_resnet_head(const std::string& name) {
  if (name == "classifier") return ResNetHead::Classifier;
  if (name == "avgpool") return ResNetHead::GlobalAvgPool;
  if (name == "spatial_softmax") return ResNetHead::SpatialSoftmax;
  throw Error("ResNet18: unknown head '" + name + "' (known: classifier, avgpool, spatial_softmax)");
}

BasicBlock::BasicBlock(int64_t in, int64_t out, int64_t stride, ResNetNorm norm, Generator& gen) {
  conv1 = register_module("conv1", make_conv(in, out, 3, stride, 1, gen));
  bn1 = register_module("bn1", make_norm(norm, out));
  conv2 = register_module("conv2", make_conv(out, out, 3, 1, 1, gen));
  bn2 = register_module("bn2", make_norm(norm, out));
  if (stride != 1 || in != out) {
    downsample = std::make_shared<Sequential>();
    downsample->push_back(make_conv(in, out, 1, stride, 0, gen));
    downsample->push_back(make_norm(norm, out));
    register_module("downsample", downsample);
  }
}

Tensor BasicBlock::forward(const Tensor& x) {
  Tensor y = relu(bn1->forward(conv1->forward(x)));
  y = bn2->forward(conv2->forward(y));
  return relu(add(y, downsample ? downsample->forward(x) : x));
}

ResNet18::ResNet18(const ResNet18Options& o, Generator& gen) : options_(o) {
  require(o.head != ResNetHead::Classifier || o.num_classes > 0, "num_classes must be positive");
  require(o.head != ResNetHead::SpatialSoftmax || (o.num_keypoints > 0 && o.feature_dim > 0),
          "num_keypoints and feature_dim must be positive");
  require(o.keypoint_temperature > 0 && std::isfinite(o.keypoint_temperature), "keypoint_temperature must be positive");
  conv1 = register_module("conv1", make_conv(3, 64, 7, 2, 3, gen));
  bn1 = register_module("bn1", make_norm(o.norm, 64));
  layer1 = register_module("layer1", make_layer(64, 64, 1, o.norm, gen));
  layer2 = register_module("layer2", make_layer(64, 128, 2, o.norm, gen));
  layer3 = register_module("layer3", make_layer(128, 256, 2, o.norm, gen));
  layer4 = register_module("layer4", make_layer(256, 512, 2, o.norm, gen));
  if (o.head == ResNetHead::Classifier) {
    fc = register_module("fc", std::make_shared<Linear>(512, o.num_classes, gen));
  } else if (o.head == ResNetHead::SpatialSoftmax) {
    auto pool = register_module("pool", std::make_shared<KeypointPool>(512, o.num_keypoints, gen));
    keypoints = pool->nets;
    proj = register_module("proj", std::make_shared<Linear>(2 * o.num_keypoints, o.feature_dim, gen));
  }
}

Tensor ResNet18::features(const Tensor& x) {
  if (!x.defined() || x.ndim() != 4 || x.dim(1) != 3)
    throw Error("ResNet18: expected input (N,3,H,W), got " + (x.defined() ? shape_str(x) : "undefined"));
  if (x.dim(2) < 2 || x.dim(3) < 2)
    throw Error("ResNet18: input " + shape_str(x) + " is too small (H and W must be >= 2)");
  Tensor y = max_pool2d(relu(bn1->forward(conv1->forward(x))), 3, 2, 1);
  return layer4->forward(layer3->forward(layer2->forward(layer1->forward(y))));
}

Tensor ResNet18::forward(const Tensor& x) {
  Tensor f = features(x);
  switch (options_.head) {
    case ResNetHead::Classifier: return fc->forward(flatten(global_avg_pool2d(f), 1));
    case ResNetHead::GlobalAvgPool: return flatten(global_avg_pool2d(f), 1);
    case ResNetHead::SpatialSoftmax: {
      Tensor logits = keypoints->forward(f);
      if (options_.keypoint_temperature != 1.0) logits = logits * float(1.0 / options_.keypoint_temperature);
      Tensor y = proj->forward(flatten(spatial_softmax(logits), 1));
      return options_.feature_relu ? relu(y) : y;
    }
  }
  return f;
}

LoadResult ResNet18::load_state_dict(const NamedTensors& state, bool strict) {
  if (options_.norm == ResNetNorm::GroupNorm) {
    for (const auto& kv : state) {
      const std::string& k = kv.first;
      for (const char* stat : {".running_mean", ".running_var", ".num_batches_tracked"}) {
        const std::string s(stat);
        if (k.size() >= s.size() && k.compare(k.size() - s.size(), s.size(), s) == 0)
          throw Error("ResNet18 (GroupNorm): the state dict holds BatchNorm statistics ('" + k +
                      "'): these are BatchNorm weights, which a GroupNorm model cannot load "
                      "(build the model with norm = BatchNorm2d to use them)");
      }
    }
  }
  return Module::load_state_dict(state, strict);
}

void load_resnet18_safetensors(ResNet18& model, const std::string& path) {
  const io::SafetensorsFile file = io::read_safetensors(path);
  try {
    model.load_state_dict(io::named_tensors(file));
  } catch (const Error& e) {
    throw Error(path + ": " + e.what());
  }
}

}  // namespace ipress::nn
