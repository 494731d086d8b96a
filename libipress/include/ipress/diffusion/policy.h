#pragma once
// DiffusionPolicy: Diffusion Policy's hybrid image policy with obs_as_global_cond (reference
// notes sections 2-7) plus this project's low-dimensional inputs chosen by the strategy.
//   per obs frame (To of them): image (3,H,W) in [0,1] -> crop (random in training, centre in
//     eval; vision/crop.h) -> [-1,1] -> encoder -> F features; low-dim vector (normalised
//     min-max: button state and/or AST features, see Strategy; optionally through a learned
//     Linear, PolicyConfig::low_dim_embed) appended;
//   global_cond = time-major concat over To frames -> (B, To * (F + D_low));
//   ConditionalUnet1D denoises normalised action trajectories (B, T, Da), epsilon prediction,
//   DDPM (100 steps, squaredcos_cap_v2) in training, DDIM with K steps at inference.
// Module children (checkpoint names): "obs_encoder.*" (nn::ResNet18 GroupNorm + SpatialSoftmax,
// or the mid-size "small" / test-size "tiny" encoder), "model.*" (the U-Net). Normalisers are
// saved beside them.
#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "ipress/base/rng.h"
#include "ipress/diffusion/normalizer.h"
#include "ipress/diffusion/sampler.h"
#include "ipress/diffusion/scheduler.h"
#include "ipress/nn/ast.h"
#include "ipress/nn/module.h"
#include "ipress/nn/unet1d.h"
#include "ipress/vision/color.h"

namespace ipress::diffusion {

/// What the policy sees besides the wrist image.
///   vision-only: nothing; oracle: true button state (training and inference);
///   soft-sensor: true state in training, the AST's predicted state at inference;
///   deep-fusion-logits / deep-fusion-embedding / generic-embedding: AST features per step from a
///   FeatureSource (the feature cache, issue #5).
enum class Strategy { VisionOnly, Oracle, SoftSensor, DeepFusionLogits, DeepFusionEmbedding, GenericEmbedding };
Strategy parse_strategy(const std::string& name);  // throws listing the known names
std::string strategy_name(Strategy s);
bool strategy_uses_button_state(Strategy s);  // oracle, soft-sensor
bool strategy_uses_features(Strategy s);      // the three AST-feature strategies

/// Per-(episode, step) float features, e.g. AST embeddings/logits from a cache.
class FeatureSource {
 public:
  virtual ~FeatureSource() = default;
  virtual int64_t dim() const = 0;
  /// Features of `step` of episode `episode` (dim() floats); throws ipress::Error if absent.
  virtual std::vector<float> features(const std::string& episode, int64_t step) const = 0;
  /// Identifies the model that produced the features (stored in policy checkpoints).
  virtual std::string hash() const = 0;
};

struct PolicyConfig {
  Strategy strategy = Strategy::VisionOnly;
  std::string preset = "quick";       // "quick" | "paper" (see preset_config)
  HorizonOptions horizons;            // T 16, To 2, Ta 1
  int64_t action_dim = 3;
  int64_t image_height = 0, image_width = 0;  // input frames
  int64_t crop_height = 0, crop_width = 0;    // crop (about 90% of the input)
  std::string encoder = "resnet18";   // "resnet18" (GroupNorm + SpatialSoftmax) | "small" (CPU budget) | "tiny" (tests)
  int64_t feature_dim = 64;           // encoder output per frame
  /// SpatialSoftmax temperature of every encoder: softmax(keypoint logits / T) over the map.
  /// 1 is robomimic's / Diffusion Policy's; the quick pipeline trains its small encoder at 0.1
  /// (bench/RESULTS.md, "Pipeline", session 10). Checkpoints without the key load as 1.
  double keypoint_temperature = 1.0;
  int64_t low_dim = 0;                // button state (1) and/or AST features per frame
  /// > 0: the normalised low-dim input of each frame passes through a learned Linear(low_dim,
  /// low_dim_embed) (child "low_dim_encoder") before it joins the image features, so a wide AST
  /// embedding enters the global condition with about the weight of the image features instead of
  /// low_dim separately min-max-scaled values (bench/RESULTS.md, "Study"). 0: concatenated as is
  /// (Diffusion Policy's low-dim keys; checkpoints without the key). The Linear computes in
  /// float32 even under --matmul-precision medium (nn::LinearOptions::float32).
  int64_t low_dim_embed = 0;
  /// Which AST vector the embedding strategies read per step (nn::AstPooling; "ast_pooling" in
  /// the JSON, absent = cls, as before the option). Other strategies keep Cls.
  nn::AstPooling ast_pooling = nn::AstPooling::Cls;
  std::vector<int64_t> down_dims = {64, 128, 256};
  int64_t step_embed_dim = 128;
  int64_t kernel_size = 5;
  int64_t num_inference_steps = 8;    // DDIM K
  std::string feature_hash;           // FeatureSource::hash() for AST strategies

  /// What one frame adds to the global condition besides the image features.
  int64_t low_dim_width() const { return low_dim > 0 && low_dim_embed > 0 ? low_dim_embed : low_dim; }
  int64_t global_cond_dim() const { return horizons.n_obs_steps * (feature_dim + low_dim_width()); }
  std::string to_json() const;
  static PolicyConfig from_json(const std::string& text);  // throws on missing/bad fields
};

/// quick: down dims (64,128,256), DDIM 8; paper: (256,512,1024), DDIM 16. Crop 90% of the image
/// (rounded down to even). low_dim from the strategy (1 for button state, feature_dim for AST).
PolicyConfig preset_config(const std::string& preset, Strategy strategy, int64_t image_height, int64_t image_width,
                           int64_t ast_feature_dim = 0);

/// One training batch: raw (un-normalised) data.
struct PolicyBatch {
  Tensor images;   // (B*To, 3, H, W) in [0,1], frame-major within a sample (b0t0, b0t1, b1t0, ...)
  Tensor low_dim;  // (B, To, low_dim) or undefined when low_dim == 0
  Tensor actions;  // (B, T, action_dim)
};

/// One observation at control step t for act(): the wrist frame (H,W,3) uint8 as in the
/// dataset, and the low-dim vector of the strategy (empty for vision-only; for soft-sensor the
/// caller passes the AST's predicted state here).
struct ObsFrame {
  std::vector<uint8_t> rgb;
  std::vector<float> low_dim;
};

struct ActResult {
  std::vector<float> action;     // (action_dim), the first executed action (index To-1)
  Tensor trajectory;             // (1, T, action_dim) un-normalised
  double latency_ms = 0;         // wall time of the call (reported, never part of results)
  double encode_ms = 0;          // of which: image encoder (new frames only when cached)
  int64_t frames_encoded = 0;    // frames run through the encoder in this call
};

class DiffusionPolicy : public nn::Module {
 public:
  DiffusionPolicy(const PolicyConfig& config, Generator& gen);
  std::string type_name() const override { return "DiffusionPolicy"; }
  const PolicyConfig& config() const { return config_; }

  /// Normalisers live in buffers "normalizer.action_scale/_offset" and
  /// "normalizer.low_dim_scale/_offset" (so checkpoints and EMA copies carry them); set them
  /// once, fitted on the training data, before training.
  void set_normalizers(const LinearNormalizer& action, const LinearNormalizer& low_dim);
  LinearNormalizer action_normalizer() const;
  LinearNormalizer low_dim_normalizer() const;  // empty when low_dim == 0

  /// Global condition (B, To*(F+D_low)) from raw images and low-dim inputs; training mode crops
  /// randomly and then colour-jitters every image independently (set_color_jitter; gen), eval
  /// mode centre-crops only.
  /// slice: the batch is rows of a larger one whose random draws gen makes (base/rng.h RowSlice).
  Tensor encode_obs(const Tensor& images, const Tensor& low_dim, Generator& gen, const RowSlice& slice = {});
  /// Denoising loss: t ~ U{0..N-1}, eps ~ N(0,I) from gen, MSE(eps^, eps) on normalised actions.
  /// With a slice, the draws are those of the whole batch and the loss is this shard's MSE times
  /// its share of the batch (n / total), so the shards' losses and gradients sum to the whole's.
  Tensor compute_loss(const PolicyBatch& batch, Generator& gen, const RowSlice& slice = {});
  /// DDIM sampling with K = config().num_inference_steps (or `steps` if > 0), or DDPM over all
  /// 100 train steps when ddpm is true (DP's DDPM config); returns the un-normalised trajectory
  /// (B, T, action_dim). Runs without the tape.
  Tensor predict_action(const Tensor& images, const Tensor& low_dim, Generator& gen, int64_t steps = 0,
                        bool ddpm = false);

  /// Closed-loop step: history holds the latest observations (oldest first, at least one; only
  /// the last To are used, padded at episode start by repeating the earliest, as DP's
  /// MultiStepWrapper); DDIM with K steps (config default if steps <= 0). Eval mode, no tape.
  /// Encoder cache: the encoder features (eval-mode centre crop, so a function of the frame alone)
  /// of the frames of the previous call are kept and reused for frames with byte-identical rgb, so
  /// with To = 2 each tick encodes only its new frame. Cached and uncached results agree to float
  /// rounding (a frame encoded alone vs in a batch of To); the cache changes no random draws.
  ActResult act(const std::vector<ObsFrame>& history, Generator& gen, int64_t steps = 0, bool ddpm = false);
  /// Turns the encoder cache on (default) or off (the reference path: all To frames every call).
  void set_obs_cache(bool enabled) { obs_cache_enabled_ = enabled; reset_cache(); }
  /// Forgets cached frames (e.g. at the start of an episode; never needed for correctness).
  void reset_cache() { obs_cache_.clear(); }

  nn::ConditionalUnet1D& unet() { return *unet_; }
  /// Training-mode colour jitter (vision/color.h; default all strengths 0 = off). Not saved in
  /// checkpoints (evaluation never jitters).
  void set_color_jitter(const vision::ColorJitterOptions& options) { jitter_ = options; }
  const vision::ColorJitterOptions& color_jitter() const { return jitter_; }

 private:
  PolicyConfig config_;
  std::shared_ptr<nn::UnaryModule> encoder_;
  std::shared_ptr<nn::UnaryModule> low_encoder_;  // null unless low_dim_embed > 0
  std::shared_ptr<nn::ConditionalUnet1D> unet_;
  /// Denoising loop from the global condition (B, cond) -> normalised trajectory (no tape).
  Tensor sample(const Tensor& cond, Generator& gen, int64_t steps, bool ddpm);

  DdpmScheduler ddpm_;
  Tensor action_scale_, action_offset_, low_scale_, low_offset_;
  struct CachedFrame {
    std::vector<uint8_t> rgb;
    std::vector<float> features;  // (feature_dim)
  };
  std::vector<CachedFrame> obs_cache_;
  vision::ColorJitterOptions jitter_;
  bool obs_cache_enabled_ = true;
};

constexpr const char* kPolicyModelType = "diffusion_policy";
/// Reads a policy checkpoint (io/checkpoint.h, model_type "diffusion_policy", model_config =
/// PolicyConfig JSON) and builds the policy from its own config.
std::shared_ptr<DiffusionPolicy> load_policy(const std::string& path);

}  // namespace ipress::diffusion
