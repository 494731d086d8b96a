// diffusion/policy.h: strategy names, presets (crop = 90% of the image rounded down to even,
// U-Net dims, DDIM steps, low-dim size per strategy), config JSON round trip, the global
// condition's time-major layout and size, normalisers carried through a checkpoint, act()'s
// history padding (one frame = that frame repeated) and input errors; act() against the Tensor path
// tick by tick. Tiny encoder, small U-Net; the "small" encoder's layout, gradients and checkpoint;
// the keypoint temperature.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <map>
#include <nlohmann/json.hpp>

#include "ipress/base/error.h"
#include "ipress/core/autograd.h"
#include "ipress/core/ops.h"
#include "ipress/diffusion/policy.h"
#include "ipress/io/checkpoint.h"
#include "ipress/nn/linear.h"
#include "ipress/vision/crop.h"

using namespace ipress;
using namespace ipress::diffusion;

namespace {

PolicyConfig small_config(Strategy s) {
  PolicyConfig c = preset_config("quick", s, 20, 24, 0);
  c.encoder = "tiny";
  c.feature_dim = 8;
  c.down_dims = {16, 32, 64};
  c.step_embed_dim = 16;
  return c;
}

// Saves `policy` as a policy checkpoint (its config as the model config) in the temp directory
// under `file`, loads it back with load_policy and removes the file.
std::shared_ptr<DiffusionPolicy> round_trip(const DiffusionPolicy& policy, const std::string& file) {
  const std::string path = (std::filesystem::temp_directory_path() / file).string();
  io::CheckpointMeta meta;
  meta.model_type = kPolicyModelType;
  meta.model_config = policy.config().to_json();
  io::save_checkpoint(path, policy, meta);
  auto loaded = load_policy(path);
  std::filesystem::remove(path);
  return loaded;
}

}  // namespace

TEST(Policy, StrategiesAndPresets) {
  for (const char* n : {"vision-only", "oracle", "soft-sensor", "deep-fusion-logits", "deep-fusion-embedding",
                        "generic-embedding"})
    EXPECT_EQ(strategy_name(parse_strategy(n)), n);
  EXPECT_THROW(parse_strategy("vision"), Error);
  PolicyConfig q = preset_config("quick", Strategy::Oracle, 240, 320);
  EXPECT_EQ(q.crop_height, 216);  // DP's real-robot crop of 240x320
  EXPECT_EQ(q.crop_width, 288);
  EXPECT_EQ(q.low_dim, 1);
  EXPECT_EQ(q.down_dims, (std::vector<int64_t>{64, 128, 256}));
  EXPECT_EQ(q.num_inference_steps, 8);
  EXPECT_EQ(q.global_cond_dim(), 2 * (64 + 1));
  PolicyConfig p = preset_config("paper", Strategy::DeepFusionEmbedding, 120, 160, 768);
  EXPECT_EQ(p.down_dims, (std::vector<int64_t>{256, 512, 1024}));
  EXPECT_EQ(p.num_inference_steps, 16);
  EXPECT_EQ(p.low_dim, 768);
  EXPECT_EQ(p.crop_height, 108);
  EXPECT_EQ(p.crop_width, 144);
  try {
    preset_config("quick", Strategy::GenericEmbedding, 120, 160, 0);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("generic-embedding needs --ast CKPT"), std::string::npos) << e.what();
  }
  EXPECT_THROW(preset_config("huge", Strategy::VisionOnly, 120, 160), Error);
  const PolicyConfig back = PolicyConfig::from_json(p.to_json());
  EXPECT_EQ(back.to_json(), p.to_json());
  EXPECT_THROW(PolicyConfig::from_json("{\"strategy\":\"oracle\"}"), Error);
  // ast_pooling: written only when not cls (older checkpoints read as cls), round-trips, checked.
  EXPECT_EQ(p.to_json().find("ast_pooling"), std::string::npos);
  EXPECT_EQ(back.ast_pooling, nn::AstPooling::Cls);
  PolicyConfig pm = p;
  pm.ast_pooling = nn::AstPooling::PatchMax;
  EXPECT_EQ(PolicyConfig::from_json(pm.to_json()).ast_pooling, nn::AstPooling::PatchMax);
  std::string bad = pm.to_json();
  bad.replace(bad.find("patch-max"), 9, "mean");
  EXPECT_THROW(PolicyConfig::from_json(bad), Error);
}

TEST(Policy, GlobalConditionLayoutAndNormalisers) {
  Generator gen(1);
  DiffusionPolicy policy(small_config(Strategy::Oracle), gen);
  policy.set_normalizers(LinearNormalizer({2.f, 2.f, 2.f}, {0.f, 0.f, 0.f}), LinearNormalizer({2.f}, {-1.f}));
  policy.eval();
  Tensor images = uniform({4, 3, 20, 24}, 0.f, 1.f, gen);  // B = 2, To = 2
  Tensor low = from_vector({0.f, 1.f, 1.f, 1.f}, {2, 2, 1});
  NoGradGuard ng;
  Tensor c = policy.encode_obs(images, low, gen);
  ASSERT_EQ(c.shape(), Shape({2, 2 * (8 + 1)}));
  // time-major: [feat(t0) (8), state(t0), feat(t1), state(t1)]; state normalised 2x - 1
  EXPECT_FLOAT_EQ(c.at({0, 8}), -1.f);
  EXPECT_FLOAT_EQ(c.at({0, 17}), 1.f);
  EXPECT_FLOAT_EQ(c.at({1, 8}), 1.f);
  // frame 1 of sample 0 is image 1: its features sit at 9..16
  Tensor alone = policy.encode_obs(concat({narrow(images, 0, 1, 1), narrow(images, 0, 1, 1)}, 0),
                                   from_vector({1.f, 1.f}, {1, 2, 1}), gen);
  for (int i = 0; i < 8; ++i) EXPECT_NEAR(alone.at({0, i}), c.at({0, 9 + i}), 1e-5);
  EXPECT_THROW(policy.encode_obs(images, Tensor(), gen), Error);           // oracle needs the state
  EXPECT_THROW(policy.encode_obs(narrow(images, 0, 0, 3), low, gen), Error);  // 3 frames, To = 2

  auto loaded = round_trip(policy, "ipress_policy_test.safetensors");
  EXPECT_EQ(loaded->action_normalizer().scale(), std::vector<float>({2.f, 2.f, 2.f}));
  EXPECT_EQ(loaded->low_dim_normalizer().offset(), std::vector<float>({-1.f}));
  loaded->eval();
  EXPECT_EQ(loaded->encode_obs(images, low, gen).to_vector(), c.to_vector());
}

TEST(Policy, ActPadsHistoryAndChecksInputs) {
  Generator gen(2);
  DiffusionPolicy policy(small_config(Strategy::VisionOnly), gen);
  ObsFrame f;
  f.rgb.assign(20 * 24 * 3, 128);
  for (size_t i = 0; i < f.rgb.size(); i += 7) f.rgb[i] = 250;
  Generator g1(5), g2(5);
  ActResult one = policy.act({f}, g1, 4);
  ActResult two = policy.act({f, f}, g2, 4);
  EXPECT_EQ(one.trajectory.shape(), Shape({1, 16, 3}));
  EXPECT_EQ(one.trajectory.to_vector(), two.trajectory.to_vector());  // padding repeats the earliest
  EXPECT_EQ(one.action.size(), 3u);
  ObsFrame bad = f;
  bad.rgb.pop_back();
  EXPECT_THROW(policy.act({bad}, gen), Error);
  EXPECT_THROW(policy.act({}, gen), Error);
  ObsFrame with_state = f;
  with_state.low_dim = {1.f};
  EXPECT_THROW(policy.act({with_state}, gen), Error);  // vision-only takes no low-dim values
}

// The encoder cache of act(): a sequence of ticks (history of the last To frames) gives the same
// trajectories as the uncached reference path (every frame encoded every call) within 1e-5
// (float rounding: a frame encoded alone vs in a batch of two), encodes one new frame per tick
// after the first, and the low-dim input still enters per tick (oracle).
TEST(Policy, ActEncoderCacheMatchesTheUncachedPath) {
  Generator gen(3);
  DiffusionPolicy cached(small_config(Strategy::Oracle), gen);
  DiffusionPolicy plain(small_config(Strategy::Oracle), gen);
  plain.load_state_dict(cached.state_dict());
  plain.set_obs_cache(false);
  Generator fg(9);
  std::vector<ObsFrame> ticks(5);
  for (size_t t = 0; t < ticks.size(); ++t) {
    ticks[t].rgb.resize(20 * 24 * 3);
    for (auto& v : ticks[t].rgb) v = uint8_t(fg.uniform_int(256));
    ticks[t].low_dim = {t >= 3 ? 1.f : 0.f};
  }
  std::vector<ObsFrame> hist;
  for (size_t t = 0; t < ticks.size(); ++t) {
    hist.push_back(ticks[t]);
    if (hist.size() > 2) hist.erase(hist.begin());
    Generator ga(100 + t), gb(100 + t);
    const ActResult a = cached.act(hist, ga, 4), b = plain.act(hist, gb, 4);
    EXPECT_EQ(a.frames_encoded, 1) << "tick " << t;  // tick 0: the padded frame is encoded once
    EXPECT_EQ(b.frames_encoded, 2);
    const std::vector<float> va = a.trajectory.to_vector(), vb = b.trajectory.to_vector();
    ASSERT_EQ(va.size(), vb.size());
    for (size_t i = 0; i < va.size(); ++i) EXPECT_NEAR(va[i], vb[i], 1e-5) << "tick " << t << " i " << i;
  }
  // a frame that changed is re-encoded even if the history length stays the same
  hist.back().rgb[0] ^= 0xff;
  Generator gc(1);
  EXPECT_EQ(cached.act(hist, gc, 4).frames_encoded, 1);
}

// Colour jitter in training only: with the policy's jitter, training-mode encodings differ from
// the un-jittered ones and repeat exactly for the same seed; eval-mode encodings ignore it.
TEST(Policy, ColorJitterChangesTrainingImagesOnly) {
  Generator gen(4);
  DiffusionPolicy a(small_config(Strategy::VisionOnly), gen);
  DiffusionPolicy b(small_config(Strategy::VisionOnly), gen);
  b.load_state_dict(a.state_dict());
  b.set_color_jitter(vision::policy_color_jitter());
  Generator ig(7);
  Tensor images = uniform({4, 3, 20, 24}, 0.f, 1.f, ig);  // B = 2 samples x To = 2 frames
  NoGradGuard no_grad;
  a.train();
  b.train();
  auto enc = [&](DiffusionPolicy& p, uint64_t seed) {
    Generator g(seed);
    return p.encode_obs(images, Tensor(), g).to_vector();
  };
  const std::vector<float> plain = enc(a, 5), jit1 = enc(b, 5), jit2 = enc(b, 5), jit3 = enc(b, 6);
  EXPECT_NE(plain, jit1);
  EXPECT_EQ(jit1, jit2);
  EXPECT_NE(jit1, jit3);
  a.eval();
  b.eval();
  EXPECT_EQ(enc(a, 5), enc(b, 5));
  EXPECT_EQ(enc(b, 5), enc(b, 6));  // centre crop, no randomness in eval
}

// The mid-size "small" encoder: its parameters sit under obs_encoder.* with the documented shapes,
// one loss backward reaches every one of them (finite, not all zero), a checkpoint round trip
// reproduces its encodings, and an unknown encoder name is refused with the known ones listed.
TEST(Policy, SmallEncoderLayoutGradientsAndCheckpoint) {
  PolicyConfig c = small_config(Strategy::Oracle);
  c.encoder = "small";
  Generator gen(6);
  DiffusionPolicy policy(c, gen);
  std::map<std::string, Shape> shapes;
  for (const auto& [name, t] : policy.named_parameters())
    if (name.rfind("obs_encoder.", 0) == 0) shapes[name] = t.shape();
  EXPECT_EQ(shapes.size(), 16u);  // 4 convs, 3 GroupNorms, the Linear: weight and bias each
  EXPECT_EQ(shapes["obs_encoder.conv1.weight"], Shape({32, 3, 5, 5}));
  EXPECT_EQ(shapes["obs_encoder.conv3.weight"], Shape({64, 64, 3, 3}));
  EXPECT_EQ(shapes["obs_encoder.keypoints.weight"], Shape({32, 64, 1, 1}));
  EXPECT_EQ(shapes["obs_encoder.proj.weight"], Shape({8, 64}));  // 32 keypoints x (x, y) -> F = 8

  policy.set_normalizers(LinearNormalizer({2.f, 2.f, 2.f}, {0.f, 0.f, 0.f}), LinearNormalizer({1.f}, {0.f}));
  policy.train();
  Generator dg(8);
  PolicyBatch batch;
  batch.images = uniform({4, 3, 20, 24}, 0.f, 1.f, dg);
  batch.low_dim = from_vector({0.f, 0.f, 0.f, 1.f}, {2, 2, 1});
  batch.actions = uniform({2, 16, 3}, -0.1f, 0.1f, dg);
  policy.compute_loss(batch, dg).backward();
  for (const auto& [name, t] : policy.named_parameters()) {
    if (name.rfind("obs_encoder.", 0) != 0) continue;
    ASSERT_TRUE(t.grad().defined()) << name;
    double norm = 0;
    for (float g : t.grad().to_vector()) {
      ASSERT_TRUE(std::isfinite(g)) << name;
      norm += double(g) * g;
    }
    EXPECT_GT(norm, 0.0) << name;
  }

  policy.eval();
  NoGradGuard ng;
  const Tensor enc = policy.encode_obs(batch.images, batch.low_dim, gen);
  auto loaded = round_trip(policy, "ipress_policy_small.safetensors");
  EXPECT_EQ(loaded->config().encoder, "small");
  loaded->eval();
  EXPECT_EQ(loaded->encode_obs(batch.images, batch.low_dim, gen).to_vector(), enc.to_vector());

  c.encoder = "medium";
  try {
    DiffusionPolicy bad(c, gen);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("known: resnet18, small, tiny"), std::string::npos) << e.what();
  }
}

// keypoint_temperature T divides the keypoint logits before the spatial softmax, in every encoder:
// a policy at T = 1/4 encodes exactly as one at T = 1 (same initial draws) whose keypoint conv,
// weight and bias, is scaled by 4 (a power of two, so the scaling is exact in float), and
// differently from the unscaled one. T is in the config JSON (a JSON without it loads as 1) and
// survives a checkpoint; T <= 0 or NaN is refused.
TEST(Policy, KeypointTemperatureDividesTheLogits) {
  for (const std::string enc : {"tiny", "small", "resnet18"}) {
    SCOPED_TRACE(enc);
    const bool resnet = enc == "resnet18";
    PolicyConfig plain = resnet ? preset_config("quick", Strategy::VisionOnly, 72, 80, 0) : small_config(Strategy::VisionOnly);
    plain.encoder = enc;
    plain.feature_dim = 8;
    plain.down_dims = {16, 32, 64};
    plain.step_embed_dim = 16;
    PolicyConfig hot = plain;
    hot.keypoint_temperature = 0.25;
    Generator g1(3), g2(3), g3(3);
    DiffusionPolicy a(hot, g1), b(plain, g2), unscaled(plain, g3);
    {
      NoGradGuard ng;
      int scaled = 0;
      for (auto& [name, t] : b.named_parameters())
        if (name.find(resnet ? "obs_encoder.pool.nets." : "obs_encoder.keypoints.") == 0) {
          t.copy_(t * 4.f);
          ++scaled;
        }
      ASSERT_EQ(scaled, 2);  // weight and bias
    }
    a.eval();
    b.eval();
    unscaled.eval();
    Generator dg(11);
    const Tensor images = uniform({4, 3, plain.image_height, plain.image_width}, 0.f, 1.f, dg);
    NoGradGuard ng;
    const std::vector<float> ea = a.encode_obs(images, Tensor(), dg).to_vector();
    const std::vector<float> eb = b.encode_obs(images, Tensor(), dg).to_vector();
    const std::vector<float> eu = unscaled.encode_obs(images, Tensor(), dg).to_vector();
    ASSERT_EQ(ea.size(), eb.size());
    double max_diff = 0, max_change = 0;
    for (size_t i = 0; i < ea.size(); ++i) {
      max_diff = std::max(max_diff, std::fabs(double(ea[i]) - eb[i]));
      max_change = std::max(max_change, std::fabs(double(ea[i]) - eu[i]));
    }
    EXPECT_LE(max_diff, 1e-6);
    EXPECT_GT(max_change, 1e-3);
    auto loaded = round_trip(a, "ipress_policy_kp_temperature.safetensors");
    EXPECT_EQ(loaded->config().keypoint_temperature, 0.25);
    loaded->eval();
    EXPECT_EQ(loaded->encode_obs(images, Tensor(), dg).to_vector(), ea);
  }

  PolicyConfig c = small_config(Strategy::Oracle);
  c.keypoint_temperature = 0.1;
  EXPECT_EQ(PolicyConfig::from_json(c.to_json()).keypoint_temperature, 0.1);
  auto j = nlohmann::json::parse(c.to_json());
  j.erase("keypoint_temperature");
  EXPECT_EQ(PolicyConfig::from_json(j.dump()).keypoint_temperature, 1.0);
  for (double bad : {0.0, -1.0, std::nan("")}) {
    c.keypoint_temperature = bad;
    Generator gen(1);
    try {
      DiffusionPolicy p(c, gen);
      FAIL() << bad;
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find("keypoint_temperature must be a positive number"), std::string::npos)
          << e.what();
    }
  }
}

// The closed-loop path (act, on std::vectors, with the encoder cache) against the Tensor path
// (predict_action: encode_obs + sample) on the same observations and the same noise, for a policy
// whose 6-d AST-like input goes through the learned low-dim projection: a skew between training-
// time encoding and inference would show here. Also the projection's layout and checkpoint keys.
TEST(Policy, ActMatchesTheTensorPathWithALowDimProjection) {
  PolicyConfig c = preset_config("quick", Strategy::DeepFusionEmbedding, 20, 24, 6);
  c.encoder = "tiny";
  c.feature_dim = 8;
  c.down_dims = {16, 32, 64};
  c.step_embed_dim = 16;
  c.low_dim_embed = 4;
  EXPECT_EQ(c.global_cond_dim(), 2 * (8 + 4));
  Generator gen(11);
  DiffusionPolicy policy(c, gen);
  std::map<std::string, Shape> shapes;
  for (const auto& [name, t] : policy.named_parameters()) shapes[name] = t.shape();
  EXPECT_EQ(shapes.at("low_dim_encoder.weight"), Shape({4, 6}));
  EXPECT_EQ(shapes.at("low_dim_encoder.bias"), Shape({4}));
  // the projection of the raw sensor vector computes in float32 under --matmul-precision medium
  // (its products: OpsLinalg.Float32LinearKeepsFloat32UnderMediumPrecision)
  std::shared_ptr<nn::Linear> projection;
  for (const auto& [name, m] : policy.named_children())
    if (name == "low_dim_encoder") projection = std::dynamic_pointer_cast<nn::Linear>(m);
  ASSERT_NE(projection, nullptr);
  EXPECT_TRUE(projection->options().float32);
  policy.set_normalizers(LinearNormalizer({1.f, 1.f, 1.f}, {0.f, 0.f, 0.f}),
                         LinearNormalizer({0.5f, 2.f, 1.f, 1.f, 0.25f, 1.f}, {0.f, -1.f, 0.5f, 0.f, 0.f, -0.5f}));
  Generator fg(12);
  std::vector<ObsFrame> hist(2);
  std::vector<uint8_t> raw;
  std::vector<float> low;
  for (auto& f : hist) {
    f.rgb.resize(20 * 24 * 3);
    for (auto& v : f.rgb) v = uint8_t(fg.uniform_int(256));
    for (int i = 0; i < 6; ++i) f.low_dim.push_back(float(fg.normal()));
    raw.insert(raw.end(), f.rgb.begin(), f.rgb.end());
    low.insert(low.end(), f.low_dim.begin(), f.low_dim.end());
  }
  Generator ga(13), gb(13);
  const ActResult a = policy.act(hist, ga, 4);
  const Tensor b = policy.predict_action(vision::frames_to_tensor(raw.data(), 2, 20, 24), from_vector(low, {1, 2, 6}), gb, 4);
  const std::vector<float> va = a.trajectory.to_vector(), vb = b.to_vector();
  ASSERT_EQ(va.size(), vb.size());
  for (size_t i = 0; i < va.size(); ++i) EXPECT_NEAR(va[i], vb[i], 1e-5) << i;
  // the low-dim input matters: another embedding, another trajectory
  hist[1].low_dim[0] += 3.f;
  Generator gc(13);
  EXPECT_NE(policy.act(hist, gc, 4).trajectory.to_vector(), va);
  // the config round-trips the width; a config without the key means none
  EXPECT_EQ(PolicyConfig::from_json(c.to_json()).low_dim_embed, 4);
  c.low_dim_embed = 0;
  EXPECT_EQ(PolicyConfig::from_json(c.to_json()).to_json().find("low_dim_embed"), std::string::npos);
}

// The slow twin at model level: act() (frame cache, std::vector observation assembly, history
// padding) against the Tensor path predict_action() (encode_obs on a (To,3,H,W) batch + sample)
// on the same observations and the same noise, tick after tick of an episode, for a strategy
// without low-dim input, one with a raw low-dim input and one with a learned projection. A skew
// between what training sees (encode_obs) and what the robot runs (act) fails here.
TEST(Policy, ActEqualsTheTensorPathTickByTick) {
  for (const auto& [strategy, embed] : std::vector<std::pair<Strategy, int64_t>>{
           {Strategy::VisionOnly, 0}, {Strategy::SoftSensor, 0}, {Strategy::DeepFusionLogits, 3}}) {
    PolicyConfig c = preset_config("quick", strategy, 20, 24, /*ast_dim=*/2);
    c.encoder = "tiny";
    c.feature_dim = 8;
    c.down_dims = {16, 32, 64};
    c.step_embed_dim = 16;
    c.low_dim_embed = embed;
    Generator gen(21);
    DiffusionPolicy policy(c, gen);
    std::vector<float> low_scale(size_t(c.low_dim), 0.5f), low_offset(size_t(c.low_dim), 0.25f);
    policy.set_normalizers(LinearNormalizer({2.f, 1.f, 0.5f}, {0.1f, -0.2f, 0.f}),
                           c.low_dim > 0 ? LinearNormalizer(low_scale, low_offset) : LinearNormalizer());
    const int64_t to = c.horizons.n_obs_steps, px = 20 * 24 * 3;
    Generator fg(22);
    std::vector<ObsFrame> history;
    for (int tick = 0; tick < 4; ++tick) {
      ObsFrame f;
      f.rgb.resize(size_t(px));
      for (auto& v : f.rgb) v = uint8_t(fg.uniform_int(256));
      for (int64_t i = 0; i < c.low_dim; ++i) f.low_dim.push_back(float(fg.normal()));
      history.push_back(f);
      // the Tensor path's input: the last To frames, the earliest repeated at episode start
      std::vector<uint8_t> raw;
      std::vector<float> low;
      for (int64_t k = 0; k < to; ++k) {
        const ObsFrame& h = history[size_t(std::max<int64_t>(0, int64_t(history.size()) - to + k))];
        raw.insert(raw.end(), h.rgb.begin(), h.rgb.end());
        low.insert(low.end(), h.low_dim.begin(), h.low_dim.end());
      }
      const Tensor low_t = c.low_dim > 0 ? from_vector(low, {1, to, c.low_dim}) : Tensor();
      Generator ga(100 + tick), gb(100 + tick);
      const ActResult a = policy.act(history, ga, 4);
      const Tensor b = policy.predict_action(vision::frames_to_tensor(raw.data(), to, 20, 24), low_t, gb, 4);
      const std::vector<float> va = a.trajectory.to_vector(), vb = b.to_vector();
      ASSERT_EQ(va.size(), vb.size());
      double worst = 0;
      for (size_t i = 0; i < va.size(); ++i) worst = std::max(worst, double(std::fabs(va[i] - vb[i])));
      EXPECT_LT(worst, 1e-5) << strategy_name(strategy) << " tick " << tick;
      for (int64_t d = 0; d < 3; ++d)  // the executed action is the trajectory's step To-1
        EXPECT_NEAR(a.action[size_t(d)], vb[size_t((to - 1) * 3 + d)], 1e-5) << strategy_name(strategy) << " tick " << tick;
      if (tick > 0 && to > 1) {
        EXPECT_EQ(a.frames_encoded, 1) << "the cache encodes only the new frame";
      }
    }
  }
}
