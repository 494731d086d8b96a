#include "ipress/diffusion/policy.h"

#include <chrono>
#include <cmath>
#include <cstdint>

#include <nlohmann/json.hpp>

#include "ipress/base/error.h"
#include "ipress/core/autograd.h"
#include "ipress/core/ops.h"
#include "ipress/io/checkpoint.h"
#include "ipress/nn/conv.h"
#include "ipress/nn/keypoint_encoder.h"
#include "ipress/nn/linear.h"
#include "ipress/nn/norm.h"
#include "ipress/nn/resnet.h"
#include "ipress/vision/crop.h"

namespace ipress::diffusion {
namespace {

const std::vector<std::pair<Strategy, std::string>> kStrategies = {
    {Strategy::VisionOnly, "vision-only"},
    {Strategy::Oracle, "oracle"},
    {Strategy::SoftSensor, "soft-sensor"},
    {Strategy::DeepFusionLogits, "deep-fusion-logits"},
    {Strategy::DeepFusionEmbedding, "deep-fusion-embedding"},
    {Strategy::GenericEmbedding, "generic-embedding"},
};

class NormalizerBuffers : public nn::Module {
 public:
  NormalizerBuffers(int64_t action_dim, int64_t low_dim, Tensor* as, Tensor* ao, Tensor* ls, Tensor* lo) {
    *as = register_buffer("action_scale", ones({action_dim}));
    *ao = register_buffer("action_offset", zeros({action_dim}));
    if (low_dim > 0) {
      *ls = register_buffer("low_dim_scale", ones({low_dim}));
      *lo = register_buffer("low_dim_offset", zeros({low_dim}));
    }
  }
  std::string type_name() const override { return "LinearNormalizer"; }
};

int64_t even_down(double v) { return std::max<int64_t>(2, int64_t(v) / 2 * 2); }

}  // namespace

Strategy parse_strategy(const std::string& name) {
  std::string known;
  for (const auto& kv : kStrategies) {
    if (kv.second == name) return kv.first;
    known += (known.empty() ? "" : ", ") + kv.second;
  }
  throw Error("unknown strategy '" + name + "' (known: " + known + ")");
}

std::string strategy_name(Strategy s) {
  for (const auto& kv : kStrategies)
    if (kv.first == s) return kv.second;
  throw Error("strategy_name: bad strategy value");
}

bool strategy_uses_button_state(Strategy s) { return s == Strategy::Oracle || s == Strategy::SoftSensor; }
bool strategy_uses_features(Strategy s) {
  return s == Strategy::DeepFusionLogits || s == Strategy::DeepFusionEmbedding || s == Strategy::GenericEmbedding;
}

std::string PolicyConfig::to_json() const {
  nlohmann::json j;
  j["strategy"] = strategy_name(strategy);
  j["preset"] = preset;
  j["horizon"] = horizons.horizon;
  j["n_obs_steps"] = horizons.n_obs_steps;
  j["n_action_steps"] = horizons.n_action_steps;
  j["action_dim"] = action_dim;
  j["image_height"] = image_height;
  j["image_width"] = image_width;
  j["crop_height"] = crop_height;
  j["crop_width"] = crop_width;
  j["encoder"] = encoder;
  j["feature_dim"] = feature_dim;
  j["keypoint_temperature"] = keypoint_temperature;
  j["low_dim"] = low_dim;
  if (low_dim_embed > 0) j["low_dim_embed"] = low_dim_embed;  // absent: 0 (as before the option)
  if (ast_pooling != nn::AstPooling::Cls) j["ast_pooling"] = nn::ast_pooling_name(ast_pooling);  // absent: cls
  j["down_dims"] = down_dims;
  j["step_embed_dim"] = step_embed_dim;
  j["kernel_size"] = kernel_size;
  j["num_inference_steps"] = num_inference_steps;
  j["feature_hash"] = feature_hash;
  return j.dump();
}

namespace {
// An integer field of a config: a JSON integer within int64 (nlohmann's get<int64_t> of a float
// such as 3.7e60 is undefined behaviour; found by fuzz_configs).
int64_t integer(const nlohmann::json& j, const char* key) {
  const nlohmann::json& v = j.at(key);
  if (!v.is_number_integer() || (v.is_number_unsigned() && v.get<uint64_t>() > uint64_t(INT64_MAX)))
    throw Error(std::string("policy config: '") + key + "' must be an integer");
  return v.get<int64_t>();
}
std::vector<int64_t> integers(const nlohmann::json& j, const char* key) {
  const nlohmann::json& v = j.at(key);
  if (!v.is_array()) throw Error(std::string("policy config: '") + key + "' must be a list of integers");
  std::vector<int64_t> out;
  for (const auto& x : v) {
    if (!x.is_number_integer() || (x.is_number_unsigned() && x.get<uint64_t>() > uint64_t(INT64_MAX)))
      throw Error(std::string("policy config: '") + key + "' must be a list of integers");
    out.push_back(x.get<int64_t>());
  }
  return out;
}
}  // namespace

PolicyConfig PolicyConfig::from_json(const std::string& text) {
  PolicyConfig c;
  try {
    const auto j = nlohmann::json::parse(text);
    c.strategy = parse_strategy(j.at("strategy").get<std::string>());
    c.preset = j.at("preset").get<std::string>();
    c.horizons = {integer(j, "horizon"), integer(j, "n_obs_steps"),
                  integer(j, "n_action_steps")};
    c.action_dim = integer(j, "action_dim");
    c.image_height = integer(j, "image_height");
    c.image_width = integer(j, "image_width");
    c.crop_height = integer(j, "crop_height");
    c.crop_width = integer(j, "crop_width");
    c.encoder = j.at("encoder").get<std::string>();
    c.feature_dim = integer(j, "feature_dim");
    c.keypoint_temperature = j.value("keypoint_temperature", 1.0);  // absent before session 10
    c.low_dim = integer(j, "low_dim");
    c.low_dim_embed = j.contains("low_dim_embed") ? integer(j, "low_dim_embed") : 0;
    c.ast_pooling = nn::parse_ast_pooling(j.value("ast_pooling", std::string("cls")));
    c.down_dims = integers(j, "down_dims");
    c.step_embed_dim = integer(j, "step_embed_dim");
    c.kernel_size = integer(j, "kernel_size");
    c.num_inference_steps = integer(j, "num_inference_steps");
    c.feature_hash = j.at("feature_hash").get<std::string>();
  } catch (const nlohmann::json::exception& e) {
    throw Error(std::string("policy config: ") + e.what());
  }
  return c;
}

PolicyConfig preset_config(const std::string& preset, Strategy strategy, int64_t h, int64_t w, int64_t ast_dim) {
  PolicyConfig c;
  c.strategy = strategy;
  c.preset = preset;
  if (preset == "quick") {
    c.down_dims = {64, 128, 256};
    c.num_inference_steps = 8;
  } else if (preset == "paper") {
    c.down_dims = {256, 512, 1024};
    c.num_inference_steps = 16;
  } else {
    throw Error("unknown preset '" + preset + "' (known: quick, paper)");
  }
  if (h <= 0 || w <= 0) throw Error("preset_config: image size must be positive");
  c.image_height = h;
  c.image_width = w;
  c.crop_height = std::min(h, even_down(0.9 * double(h)));
  c.crop_width = std::min(w, even_down(0.9 * double(w)));
  if (strategy_uses_button_state(strategy)) c.low_dim = 1;
  if (strategy_uses_features(strategy)) {
    if (ast_dim <= 0) throw Error("strategy " + strategy_name(strategy) + " needs --ast CKPT (AST features)");
    c.low_dim = ast_dim;
  }
  return c;
}

DiffusionPolicy::DiffusionPolicy(const PolicyConfig& c, Generator& gen) : config_(c) {
  if (c.crop_height <= 0 || c.crop_width <= 0 || c.crop_height > c.image_height || c.crop_width > c.image_width)
    throw Error("DiffusionPolicy: crop " + std::to_string(c.crop_height) + "x" + std::to_string(c.crop_width) +
                " must be positive and fit the image " + std::to_string(c.image_height) + "x" +
                std::to_string(c.image_width));
  if (c.action_dim <= 0 || c.low_dim < 0 || c.feature_dim <= 0 || c.low_dim_embed < 0)
    throw Error("DiffusionPolicy: action_dim and feature_dim must be positive, low_dim and low_dim_embed >= 0");
  if (!(c.keypoint_temperature > 0) || !std::isfinite(c.keypoint_temperature))
    throw Error("DiffusionPolicy: keypoint_temperature must be a positive number, got " +
                std::to_string(c.keypoint_temperature));
  if (c.encoder == "resnet18") {
    nn::ResNet18Options ro;
    ro.norm = nn::ResNetNorm::GroupNorm;
    ro.head = nn::ResNetHead::SpatialSoftmax;
    ro.feature_dim = c.feature_dim;
    ro.keypoint_temperature = c.keypoint_temperature;
    encoder_ = register_module("obs_encoder", std::make_shared<nn::ResNet18>(ro, gen));
  } else if (c.encoder == "small") {
    // The keypoint encoders below ResNet-18 (nn/keypoint_encoder.h):
    //   tiny  (tests and smoke runs): conv5x5/2 (16) - conv3x3/2 (32), GN 4 groups, 16 keypoints.
    //   small (CPU-budget runs; ~7x tiny's FLOPs, ~1/30 of ResNet-18's at 96x128): conv5x5/2 (32) -
    //         conv3x3/2 (64) - conv3x3/1 (64), GN 8 groups, 32 keypoints. The third convolution keeps the
    //         resolution so the keypoints see a wider context (receptive field 23 input pixels) at the
    //         same localisation grid.
    encoder_ = register_module("obs_encoder", std::make_shared<nn::ConvKeypointEncoder>(
                                                  std::vector<nn::KeypointConv>{{32, 5, 2}, {64, 3, 2}, {64, 3, 1}}, 8, 32,
                                                  c.feature_dim, c.keypoint_temperature, gen));
  } else if (c.encoder == "tiny") {
    encoder_ = register_module("obs_encoder", std::make_shared<nn::ConvKeypointEncoder>(
                                                  std::vector<nn::KeypointConv>{{16, 5, 2}, {32, 3, 2}}, 4, 16, c.feature_dim,
                                                  c.keypoint_temperature, gen));
  } else {
    throw Error("DiffusionPolicy: unknown encoder '" + c.encoder + "' (known: resnet18, small, tiny)");
  }
  if (c.low_dim > 0 && c.low_dim_embed > 0) {
    // Kept in float32 under --matmul-precision medium: bfloat16 would round the sensor vector
    // itself (8 significant bits) before anything is learnt from it (bench/RESULTS.md, session 21).
    low_encoder_ = register_module(
        "low_dim_encoder", std::make_shared<nn::Linear>(nn::LinearOptions{c.low_dim, c.low_dim_embed, true, true}, gen));
  }
  nn::Unet1dOptions uo;
  uo.input_dim = c.action_dim;
  uo.global_cond_dim = c.global_cond_dim();
  uo.diffusion_step_embed_dim = c.step_embed_dim;
  uo.down_dims = c.down_dims;
  uo.kernel_size = c.kernel_size;
  unet_ = register_module("model", std::make_shared<nn::ConditionalUnet1D>(uo, gen));
  register_module("normalizer", std::make_shared<NormalizerBuffers>(c.action_dim, c.low_dim, &action_scale_,
                                                                    &action_offset_, &low_scale_, &low_offset_));
}

void DiffusionPolicy::set_normalizers(const LinearNormalizer& action, const LinearNormalizer& low_dim) {
  if (action.dim() != config_.action_dim || low_dim.dim() != config_.low_dim)
    throw Error("DiffusionPolicy::set_normalizers: dims " + std::to_string(action.dim()) + "/" +
                std::to_string(low_dim.dim()) + ", expected " + std::to_string(config_.action_dim) + "/" +
                std::to_string(config_.low_dim));
  action_scale_.copy_(from_vector(action.scale()));
  action_offset_.copy_(from_vector(action.offset()));
  if (config_.low_dim > 0) {
    low_scale_.copy_(from_vector(low_dim.scale()));
    low_offset_.copy_(from_vector(low_dim.offset()));
  }
}

LinearNormalizer DiffusionPolicy::action_normalizer() const {
  return LinearNormalizer(action_scale_.to_vector(), action_offset_.to_vector());
}

LinearNormalizer DiffusionPolicy::low_dim_normalizer() const {
  if (config_.low_dim == 0) return LinearNormalizer();
  return LinearNormalizer(low_scale_.to_vector(), low_offset_.to_vector());
}

Tensor DiffusionPolicy::encode_obs(const Tensor& images, const Tensor& low_dim, Generator& gen, const RowSlice& slice) {
  const auto& c = config_;
  const int64_t to = c.horizons.n_obs_steps;
  if (images.ndim() != 4 || images.dim(0) % to != 0 || images.dim(1) != 3 || images.dim(2) != c.image_height ||
      images.dim(3) != c.image_width)
    throw Error("DiffusionPolicy: expected images (B*" + std::to_string(to) + ",3," + std::to_string(c.image_height) +
                "," + std::to_string(c.image_width) + "), got " + shape_str(images));
  const int64_t b = images.dim(0) / to;
  Tensor crops;
  if (is_training()) {
    crops = vision::random_crop(images, c.crop_height, c.crop_width, gen, slice.times(to));
    const auto& j = jitter_;
    if (j.brightness > 0 || j.contrast > 0 || j.saturation > 0 || j.hue > 0 || j.sharpness > 0)
      crops = vision::color_jitter(crops, j, gen, slice.times(to));
  } else {
    crops = vision::center_crop(images, c.crop_height, c.crop_width);
  }
  Tensor feats = reshape(encoder_->forward(vision::to_signed_unit(crops)), {b, to, c.feature_dim});
  if (c.low_dim > 0) {
    if (!low_dim.defined() || low_dim.shape() != Shape({b, to, c.low_dim}))
      throw Error("DiffusionPolicy: expected low_dim (" + std::to_string(b) + "," + std::to_string(to) + "," +
                  std::to_string(c.low_dim) + ") for strategy " + strategy_name(c.strategy) + ", got " +
                  shape_str(low_dim));
    Tensor low = low_dim_normalizer().normalize(low_dim);
    if (low_encoder_) low = reshape(low_encoder_->forward(reshape(low, {b * to, c.low_dim})), {b, to, c.low_dim_embed});
    feats = concat({feats, low}, 2);
  }
  return reshape(feats, {b, c.global_cond_dim()});
}

Tensor DiffusionPolicy::compute_loss(const PolicyBatch& batch, Generator& gen, const RowSlice& slice) {
  const auto& c = config_;
  Tensor cond = encode_obs(batch.images, batch.low_dim, gen, slice);
  const int64_t b = cond.dim(0);
  if (!batch.actions.defined() || batch.actions.shape() != Shape({b, c.horizons.horizon, c.action_dim}))
    throw Error("DiffusionPolicy::compute_loss: expected actions (" + std::to_string(b) + "," +
                std::to_string(c.horizons.horizon) + "," + std::to_string(c.action_dim) + "), got " +
                shape_str(batch.actions));
  Tensor x0 = action_normalizer().normalize(batch.actions);
  const int64_t total = slice.rows(b), row = c.horizons.horizon * c.action_dim;
  Tensor eps = randn({total, c.horizons.horizon, c.action_dim}, gen);
  if (total != b) eps = from_vector(std::vector<float>(eps.data() + slice.first * row, eps.data() + (slice.first + b) * row), x0.shape());
  std::vector<int64_t> t(b);
  std::vector<float> tf(b);
  const int64_t n = ddpm_.schedule().num_train_timesteps();
  for (int64_t i = 0; i < total; ++i) {
    const int64_t ti = int64_t(gen.uniform_int(uint64_t(n)));
    if (i < slice.first || i >= slice.first + b) continue;
    t[i - slice.first] = ti;
    tf[i - slice.first] = float(ti);
  }
  Tensor xt = ddpm_.add_noise(x0, eps, t);
  Tensor pred = unet_->forward(xt, from_vector(tf), cond);
  Tensor loss = mse_loss(pred, eps);
  return total == b ? loss : mul(loss, float(double(b) / double(total)));
}

Tensor DiffusionPolicy::sample(const Tensor& cond, Generator& gen, int64_t steps, bool ddpm) {
  NoGradGuard no_grad;
  const int64_t b = cond.dim(0);
  Tensor x = randn({b, config_.horizons.horizon, config_.action_dim}, gen);
  // FiLM split: the global-condition half of every FiLM Linear once per call, not once per step.
  const nn::ConditionalUnet1D::GlobalCondCache film = unet_->precompute_global(cond);
  auto eps = [&](int64_t t) { return unet_->forward(x, full({b}, float(t)), film); };
  if (ddpm) {
    for (int64_t t : ddpm_.timesteps()) x = ddpm_.step(eps(t), t, x, gen);
  } else {
    DdimScheduler ddim(steps > 0 ? steps : config_.num_inference_steps);
    for (int64_t t : ddim.timesteps()) x = ddim.step(eps(t), t, x);
  }
  return x;
}

Tensor DiffusionPolicy::predict_action(const Tensor& images, const Tensor& low_dim, Generator& gen, int64_t steps,
                                       bool ddpm) {
  NoGradGuard no_grad;
  const bool was_training = is_training();
  eval();
  Tensor cond = encode_obs(images, low_dim, gen);
  Tensor x = sample(cond, gen, steps, ddpm);
  train(was_training);
  return action_normalizer().unnormalize(x);
}

ActResult DiffusionPolicy::act(const std::vector<ObsFrame>& history, Generator& gen, int64_t steps, bool ddpm) {
  using clock = std::chrono::steady_clock;
  const auto start = clock::now();
  const auto& c = config_;
  if (history.empty()) throw Error("DiffusionPolicy::act: empty observation history");
  const int64_t to = c.horizons.n_obs_steps, px = c.image_height * c.image_width * 3;
  std::vector<const ObsFrame*> frames;
  for (int64_t k = 0; k < to; ++k) {
    const int64_t i = std::max<int64_t>(0, int64_t(history.size()) - to + k);
    const ObsFrame& f = history[size_t(i)];
    if (int64_t(f.rgb.size()) != px || int64_t(f.low_dim.size()) != c.low_dim)
      throw Error("DiffusionPolicy::act: frame of " + std::to_string(f.rgb.size()) + " bytes and " +
                  std::to_string(f.low_dim.size()) + " low-dim values, expected " + std::to_string(px) + " and " +
                  std::to_string(c.low_dim));
    frames.push_back(&f);
  }
  NoGradGuard no_grad;
  const bool was_training = is_training();
  eval();
  ActResult r;
  // encoder features per frame: cached ones (and repeats within this call) reused, the others
  // encoded together in one batch
  std::vector<CachedFrame> next(static_cast<size_t>(to));
  std::vector<int64_t> todo;              // frame positions to encode
  std::vector<int64_t> copy_of(size_t(to), -1);  // position whose encoding a repeated frame shares
  for (int64_t k = 0; k < to && obs_cache_enabled_; ++k) {
    const std::vector<uint8_t>& rgb = frames[size_t(k)]->rgb;
    for (int64_t j = 0; j < k && copy_of[size_t(k)] < 0; ++j)
      if (frames[size_t(j)]->rgb == rgb) copy_of[size_t(k)] = copy_of[size_t(j)] >= 0 ? copy_of[size_t(j)] : j;
    if (copy_of[size_t(k)] >= 0) continue;
    for (const CachedFrame& cf : obs_cache_)
      if (cf.rgb == rgb) {
        next[size_t(k)] = cf;
        break;
      }
    if (next[size_t(k)].features.empty()) todo.push_back(k);
  }
  if (!obs_cache_enabled_)
    for (int64_t k = 0; k < to; ++k) todo.push_back(k);
  if (!todo.empty()) {
    const auto t0 = clock::now();
    std::vector<uint8_t> raw;
    raw.reserve(size_t(px) * todo.size());
    for (int64_t k : todo) raw.insert(raw.end(), frames[size_t(k)]->rgb.begin(), frames[size_t(k)]->rgb.end());
    Tensor images = vision::frames_to_tensor(raw.data(), int64_t(todo.size()), c.image_height, c.image_width);
    Tensor crops = vision::center_crop(images, c.crop_height, c.crop_width);
    const std::vector<float> feats = encoder_->forward(vision::to_signed_unit(crops)).to_vector();
    for (size_t j = 0; j < todo.size(); ++j) {
      CachedFrame& cf = next[size_t(todo[j])];
      cf.rgb = frames[size_t(todo[j])]->rgb;
      cf.features.assign(feats.begin() + int64_t(j) * c.feature_dim, feats.begin() + int64_t(j + 1) * c.feature_dim);
    }
    r.frames_encoded = int64_t(todo.size());
    r.encode_ms = std::chrono::duration<double, std::milli>(clock::now() - t0).count();
  }
  for (int64_t k = 0; k < to; ++k)
    if (copy_of[size_t(k)] >= 0) next[size_t(k)] = next[size_t(copy_of[size_t(k)])];
  // global condition, time-major: [features_t, normalised (and encoded) low-dim_t] for t = 0..To-1
  std::vector<float> lows;
  if (c.low_dim > 0) {
    for (int64_t k = 0; k < to; ++k) lows.insert(lows.end(), frames[size_t(k)]->low_dim.begin(), frames[size_t(k)]->low_dim.end());
    low_dim_normalizer().normalize_inplace(lows.data(), to);
    if (low_encoder_) lows = low_encoder_->forward(from_vector(lows, {to, c.low_dim})).to_vector();
  }
  const int64_t lw = c.low_dim_width();
  std::vector<float> cond;
  cond.reserve(size_t(c.global_cond_dim()));
  for (int64_t k = 0; k < to; ++k) {
    const CachedFrame& cf = next[size_t(k)];
    cond.insert(cond.end(), cf.features.begin(), cf.features.end());
    cond.insert(cond.end(), lows.begin() + k * lw, lows.begin() + (k + 1) * lw);
  }
  if (obs_cache_enabled_) obs_cache_ = std::move(next);
  Tensor x = sample(from_vector(cond, {1, c.global_cond_dim()}), gen, steps, ddpm);
  train(was_training);
  r.trajectory = action_normalizer().unnormalize(x);
  const float* p = r.trajectory.data() + (to - 1) * c.action_dim;
  r.action.assign(p, p + c.action_dim);
  r.latency_ms = std::chrono::duration<double, std::milli>(clock::now() - start).count();
  return r;
}

std::shared_ptr<DiffusionPolicy> load_policy(const std::string& path) {
  const io::CheckpointMeta meta = io::read_checkpoint_meta(path);
  if (meta.model_type != kPolicyModelType)
    throw Error(path + ": holds a '" + meta.model_type + "' model, not a diffusion policy");
  auto policy = io::build_checkpoint_model(path, [&] {
    Generator gen(0);
    return std::make_shared<DiffusionPolicy>(PolicyConfig::from_json(meta.model_config), gen);
  });
  io::load_checkpoint(path, *policy, kPolicyModelType, meta.model_config);
  return policy;
}

}  // namespace ipress::diffusion
