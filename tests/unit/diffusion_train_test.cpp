// diffusion/train.h + policy.h end to end on three synthetic demonstrations (16x16 images whose
// colour and square row name the episode, the square moving with the step; one constant action
// per episode), written with data::write_dataset_file:
//   - overfitting: 1500 steps (tiny encoder, U-Net (16,32,64), lr 1e-3), the logged denoising loss
//     falls by >= 10x, and DDPM-100 samples of the saved EMA policy reproduce the demonstrated
//     action windows with a mean absolute error < 0.1 in normalised units ([-1,1] over the data
//     range); DDIM-8 and DDIM-16 (act()'s sampler) stay below 0.4. Why DDIM is looser (measured,
//     bench/RESULTS.md "DDIM accuracy"): the scheduler matches diffusers' DDIMScheduler (DP's
//     settings); DDIM is deterministic, so the model's eps errors are not washed out by fresh noise
//     as in DDPM, and it shrinks with training: MAE DDIM-16 0.19-0.29 at 1500 steps, 0.030 at 4000
//     (DDPM 0.056 -> 0.0066). DDIM-100 is worse than DDIM-16 with DP's semantics (0.11 at 4000
//     steps: x0^ = (x - sqrt(1-acp) eps^)/sqrt(acp) is clipped at every high-t step, acp_99 = 2.4e-7)
//     and fine with diffusers' use_clipped_model_output (0.017); both are printed;
//   - outputs: checkpoint loads back, JSONL log and SVG curve exist;
//   - resume: 20 steps + --resume to 30 gives the same weights as 30 steps in one run;
//   - errors: AST strategies without a feature source, too-short episodes, bad strategy name.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>

#include "ipress/base/error.h"
#include "ipress/core/autograd.h"
#include "ipress/core/ops.h"
#include "ipress/data/dataset.h"
#include "ipress/diffusion/train.h"
#include "ipress/io/checkpoint.h"
#include "ipress/vision/crop.h"

using namespace ipress;
using namespace ipress::diffusion;

namespace {

constexpr int kH = 16, kW = 16, kT = 24;

std::string tmp_dir() { return (std::filesystem::temp_directory_path() / "ipress_diffusion_train_test").string(); }

// One constant velocity per episode (the middle episode's lies inside the normalised range, not on
// the clip bound): a tiny encoder learns which episode it sees within a few hundred steps, while
// locating the step from the square's position takes far longer than a unit test may run.
std::array<float, 3> demo_action(int ep, int t) {
  (void)t;
  if (ep == 0) return {0.01f, 0.005f, -0.004f};
  if (ep == 1) return {-0.01f, -0.005f, 0.003f};
  return {0.004f, 0.001f, 0.f};
}

data::EpisodeRecord demo(int ep) {
  data::EpisodeRecord r;
  r.seed = uint64_t(ep);
  r.button_type = "tactile_12mm";
  r.image_height = kH;
  r.image_width = kW;
  for (int t = 0; t < kT; ++t) {
    r.actions.push_back(demo_action(ep, t));
    r.eef_pos.push_back({0.f, 0.f, 0.1f});
    r.button_state.push_back(t >= kT / 2 ? 1 : 0);
    const int sx = (t * (kW - 5)) / (kT - 1), sy = 1 + ep * 5;  // square: episode (y) and step (x)
    for (int y = 0; y < kH; ++y)
      for (int x = 0; x < kW; ++x) {
        const bool sq = x >= sx && x < sx + 5 && y >= sy && y < sy + 5;
        r.wrist_rgb.push_back(sq ? 255 : uint8_t(30 + 70 * ep));
        r.wrist_rgb.push_back(sq ? 255 : 60);
        r.wrist_rgb.push_back(sq ? 255 : uint8_t(170 - 70 * ep));
      }
  }
  r.mic_preroll_samples = 144000;
  r.mic.assign(size_t(r.mic_preroll_samples + kT * 4800), 0.f);
  r.wrench.assign(size_t(kT * 100), std::array<float, 6>{});
  r.pressed = r.retracted = r.success = true;
  r.press_step = kT / 2;
  return r;
}

std::string make_demos(const std::string& name) {
  const std::string dir = tmp_dir();
  std::filesystem::create_directories(dir);
  const std::string path = dir + "/" + name;
  std::filesystem::remove(path);
  data::DatasetInfo info;
  data::write_dataset_file(path, info, {demo(0), demo(1), demo(2)}, 0.0, 0, true);
  return path;
}

TrainOptions small_options(const std::string& data, const std::string& out) {
  TrainOptions o;
  o.data_path = data;
  o.out_path = out;
  o.encoder = "tiny";
  o.down_dims = {16, 32, 64};
  o.step_embed_dim = 32;
  o.batch_size = 16;
  o.lr = 1e-3;
  o.warmup_steps = 20;
  o.log_every = 10;
  o.threads = 1;
  o.progress = ProgressBar::Mode::Quiet;
  return o;
}

}  // namespace

TEST(DiffusionTrain, OverfitsTwoDemonstrations) {
  const std::string data = make_demos("overfit.h5");
  const std::string out = tmp_dir() + "/policy_overfit.safetensors";
  TrainOptions o = small_options(data, out);
  o.steps = 1500;
  o.color_jitter = {};  // the synthetic frames' colour names the episode
  const TrainResult r = train_policy(o);
  EXPECT_EQ(r.steps_done, 1500);
  EXPECT_LE(r.last_loss * 10, r.first_loss) << "first " << r.first_loss << " last " << r.last_loss;
  EXPECT_TRUE(std::filesystem::exists(out + ".log.jsonl"));
  EXPECT_TRUE(std::filesystem::exists(out + ".loss.svg"));

  auto policy = load_policy(out);
  ASSERT_EQ(policy->config().encoder, "tiny");
  const LinearNormalizer an = policy->action_normalizer();
  // MAE (normalised units) of sampled action windows against the demonstrations, for DDPM-100
  // (k = 0) and DDIM-k; the same observation windows and seeds for every sampler.
  auto mae = [&](int64_t k) {
    Generator gen(11);
    double err = 0;
    int64_t n = 0;
    for (int ep = 0; ep < 3; ++ep) {
      const data::EpisodeRecord rec = demo(ep);
      const size_t px = size_t(kH * kW * 3);
      for (int t : {0, 5, 8}) {  // windows starting at t-1 (obs t-1, t), actions t-1 .. t+14
        std::vector<ObsFrame> hist;
        for (int j = std::max(0, t - 1); j <= t; ++j)
          hist.push_back({std::vector<uint8_t>(rec.wrist_rgb.begin() + j * px, rec.wrist_rgb.begin() + (j + 1) * px), {}});
        ActResult a = policy->act(hist, gen, k, /*ddpm=*/k == 0);
        EXPECT_GT(a.latency_ms, 0.0);
        EXPECT_EQ(a.action, std::vector<float>(a.trajectory.data() + 3, a.trajectory.data() + 6));  // index To-1
        Tensor pred = an.normalize(a.trajectory);
        for (int i = 0; i < 16; ++i) {
          const auto want = demo_action(ep, std::min(std::max(t - 1 + i, 0), kT - 1));
          for (int d = 0; d < 3; ++d) {
            err += std::fabs(pred.at({0, i, d}) - (want[d] * an.scale()[d] + an.offset()[d]));
            ++n;
          }
        }
      }
    }
    return err / double(n);
  };
  // DDIM through the public pieces with either step semantics: Diffusion Policy's (eps^ as
  // predicted) or diffusers' use_clipped_model_output (eps^ re-derived from the clipped x0^).
  auto mae_ddim = [&](int64_t k, bool clipped_output) {
    SchedulerOptions so;
    so.use_clipped_model_output = clipped_output;
    Generator gen(11);
    double err = 0;
    int64_t n = 0;
    policy->eval();
    NoGradGuard ng;
    for (int ep = 0; ep < 3; ++ep) {
      const data::EpisodeRecord rec = demo(ep);
      const size_t px = size_t(kH * kW * 3);
      for (int t : {0, 5, 8}) {
        std::vector<uint8_t> fr;
        for (int j = t - 1; j <= t; ++j) {
          const int jj = std::max(0, j);
          fr.insert(fr.end(), rec.wrist_rgb.begin() + jj * px, rec.wrist_rgb.begin() + (jj + 1) * px);
        }
        Tensor cond = policy->encode_obs(vision::frames_to_tensor(fr.data(), 2, kH, kW), Tensor(), gen);
        Tensor x = randn({1, 16, 3}, gen);
        DdimScheduler ddim(k, so);
        for (int64_t ts : ddim.timesteps()) x = ddim.step(policy->unet().forward(x, full({1}, float(ts)), cond), ts, x);
        for (int i = 0; i < 16; ++i) {
          const auto want = demo_action(ep, std::min(std::max(t - 1 + i, 0), kT - 1));
          for (int d = 0; d < 3; ++d) {
            err += std::fabs(x.at({0, i, d}) - (want[d] * an.scale()[d] + an.offset()[d]));
            ++n;
          }
        }
      }
    }
    return err / double(n);
  };
  const double ddpm = mae(0), ddim8 = mae(8), ddim16 = mae(16);
  std::printf("overfit: loss %.4f -> %.4f, MAE DDPM-100 %.4f, DDIM-8 %.4f, DDIM-16 %.4f, DDIM-100 %.4f; "
              "clipped-output DDIM-8 %.4f, DDIM-16 %.4f, DDIM-100 %.4f (normalised units)\n",
              r.first_loss, r.last_loss, ddpm, ddim8, ddim16, mae(100), mae_ddim(8, true), mae_ddim(16, true),
              mae_ddim(100, true));
  EXPECT_NEAR(mae_ddim(16, false), ddim16, 1e-5);  // act()'s DDIM = the scheduler's default step
  EXPECT_LT(ddpm, 0.1) << "MAE in normalised units";
  EXPECT_LT(ddim8, 0.4) << "MAE in normalised units";
  EXPECT_LT(ddim16, 0.4) << "MAE in normalised units";
}

TEST(DiffusionTrain, ResumeEqualsOneRun) {
  const std::string data = make_demos("resume.h5");
  const std::string a = tmp_dir() + "/policy_a.safetensors";
  const std::string b = tmp_dir() + "/policy_b.safetensors";
  TrainOptions oa = small_options(data, a);
  oa.steps = 30;
  train_policy(oa);
  TrainOptions ob = small_options(data, b);
  ob.steps = 30;
  ob.stop_after = 20;
  std::filesystem::remove(b);
  EXPECT_EQ(train_policy(ob).steps_done, 20);
  // Interrupted: the EMA weights so far are in a slot file, nothing at the policy's own path.
  EXPECT_FALSE(std::filesystem::exists(b));
  EXPECT_TRUE(std::filesystem::exists(b + ".ema-a.safetensors") || std::filesystem::exists(b + ".ema-b.safetensors"));
  ob.stop_after = 0;
  ob.resume = true;
  EXPECT_EQ(train_policy(ob).steps_done, 30);
  EXPECT_TRUE(std::filesystem::exists(b));
  EXPECT_FALSE(std::filesystem::exists(b + ".ema-a.safetensors"));
  EXPECT_FALSE(std::filesystem::exists(b + ".ema-b.safetensors"));
  auto pa = load_policy(a), pb = load_policy(b);
  const auto sa = pa->state_dict(), sb = pb->state_dict();
  ASSERT_EQ(sa.size(), sb.size());
  for (size_t i = 0; i < sa.size(); ++i) EXPECT_EQ(sa[i].second.to_vector(), sb[i].second.to_vector()) << sa[i].first;
}

// A kill in the middle of a checkpoint: the next EMA slot and the log are already written for a
// later step, the train state not yet. Resuming must take the train state's own slot and log rows,
// not the newer ones, and end where an uninterrupted run ends.
TEST(DiffusionTrain, AKillInsideACheckpointResumesFromTheTrainStatesOwnStep) {
  const std::string data = make_demos("killed_checkpoint.h5");
  const std::string a = tmp_dir() + "/policy_ka.safetensors";
  const std::string b = tmp_dir() + "/policy_kb.safetensors";
  TrainOptions oa = small_options(data, a);
  oa.steps = 40;
  oa.checkpoint_every = 10;
  train_policy(oa);
  TrainOptions ob = small_options(data, b);
  ob.steps = 40;
  ob.checkpoint_every = 10;
  ob.stop_after = 20;  // train state at step 20, its EMA weights in one slot
  train_policy(ob);
  const io::CheckpointMeta state = io::read_checkpoint_meta(b + ".train.safetensors");
  ASSERT_EQ(state.step, 20);
  const std::string own = state.extra.at("ema_weights");
  const std::string other = own == "ema-a" ? "ema-b" : "ema-a";
  // the interrupted checkpoint of step 30: its EMA slot (weights of another run) and log written
  std::filesystem::copy_file(a, b + "." + other + ".safetensors", std::filesystem::copy_options::overwrite_existing);
  {
    std::ofstream log(b + ".log.jsonl", std::ios::app);
    log << "{\"loss\":9.0,\"lr\":0.001,\"step\":30}\n";
  }
  ob.stop_after = 0;
  ob.resume = true;
  EXPECT_EQ(train_policy(ob).steps_done, 40);
  auto pa = load_policy(a), pb = load_policy(b);
  const auto sa = pa->state_dict(), sb = pb->state_dict();
  ASSERT_EQ(sa.size(), sb.size());
  for (size_t i = 0; i < sa.size(); ++i) EXPECT_EQ(sa[i].second.to_vector(), sb[i].second.to_vector()) << sa[i].first;
  std::ifstream la(a + ".log.jsonl"), lb(b + ".log.jsonl");
  const std::string ta((std::istreambuf_iterator<char>(la)), {}), tb((std::istreambuf_iterator<char>(lb)), {});
  EXPECT_EQ(ta, tb) << "the log of the resumed run holds the uninterrupted run's rows, not the killed checkpoint's";
}

TEST(DiffusionTrain, Errors) {
  const std::string data = make_demos("errors.h5");
  TrainOptions o = small_options(data, tmp_dir() + "/policy_err.safetensors");
  o.steps = 1;
  o.strategy = Strategy::DeepFusionEmbedding;
  try {
    train_policy(o);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("needs --ast CKPT"), std::string::npos) << e.what();
  }
  EXPECT_THROW(parse_strategy("audio-only"), Error);
  EXPECT_EQ(parse_strategy("soft-sensor"), Strategy::SoftSensor);
  o.strategy = Strategy::Oracle;
  o.ast_pooling = nn::AstPooling::PatchMax;  // a pooling for a strategy that reads no embedding
  try {
    train_policy(o);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("applies to the embedding strategies"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("not oracle"), std::string::npos) << e.what();
  }
  o.ast_pooling = nn::AstPooling::Cls;
  // --resume with nothing to resume (a run killed before its first checkpoint) starts over
  o.resume = true;
  o.steps = 2;
  std::filesystem::remove(o.out_path + ".train.safetensors");
  EXPECT_EQ(train_policy(o).steps_done, 2);
  EXPECT_TRUE(std::filesystem::exists(o.out_path));
}

TEST(DiffusionTrain, CropFractionTemperatureAndLearningRateOptions) {
  const std::string data = make_demos("crop.h5");
  const std::string out = tmp_dir() + "/policy_crop.safetensors";
  TrainOptions o = small_options(data, out);
  o.steps = 2;
  o.strategy = Strategy::Oracle;
  o.crop_fraction = 1;  // no crop: the policy sees the whole frame in training and evaluation
  train_policy(o);
  const auto full = load_policy(out)->config();
  EXPECT_EQ(full.crop_height, full.image_height);
  EXPECT_EQ(full.crop_width, full.image_width);
  o.crop_fraction = 0.5;  // halves each side, rounded down to even
  train_policy(o);
  const auto half = load_policy(out)->config();
  EXPECT_EQ(half.crop_height, half.image_height / 2 / 2 * 2);
  EXPECT_EQ(half.crop_width, half.image_width / 2 / 2 * 2);
  for (double bad : {-0.1, 1.5}) {
    o.crop_fraction = bad;
    EXPECT_THROW(train_policy(o), Error) << bad;
  }
  o.crop_fraction = 0;
  EXPECT_EQ(half.keypoint_temperature, 1.0);  // 0 keeps Diffusion Policy's
  o.keypoint_temperature = 0.1;
  train_policy(o);
  EXPECT_EQ(load_policy(out)->config().keypoint_temperature, 0.1);
  for (double bad : {-1.0, std::nan("")}) {
    o.keypoint_temperature = bad;
    try {
      train_policy(o);
      FAIL() << bad;
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find("--keypoint-temperature must be a positive number"), std::string::npos)
          << e.what();
    }
  }
  o.keypoint_temperature = 0;
  o.lr = 0;
  EXPECT_THROW(train_policy(o), Error);
}
