// Checkpoints: model + Adam state round trip (resuming gives bit-identical training), metadata,
// and clear errors for another model/config, a non-ipress file, a newer schema, missing
// optimiser state.
#include "ipress/io/checkpoint.h"

#include <gtest/gtest.h>

#include <filesystem>

#include <unistd.h>

#include "ipress/base/error.h"
#include "ipress/base/rng.h"
#include "ipress/base/version.h"
#include "ipress/core/ops.h"
#include "ipress/kernels/conv.h"
#include "ipress/kernels/gemm.h"
#include "ipress/nn/activation.h"
#include "ipress/nn/linear.h"
#include "ipress/nn/norm.h"
#include "ipress/nn/sequential.h"

namespace fs = std::filesystem;
using namespace ipress;

namespace {

struct TempDir {
  fs::path path = fs::temp_directory_path() / ("ipress_ckpt_" + std::to_string(::getpid()));
  TempDir() { fs::create_directories(path); }
  ~TempDir() { fs::remove_all(path); }
  std::string file(const std::string& name) const { return (path / name).string(); }
};

std::shared_ptr<nn::Sequential> make_mlp(uint64_t seed, int64_t hidden = 6) {
  Generator gen(seed);
  return std::make_shared<nn::Sequential>(std::initializer_list<std::shared_ptr<nn::UnaryModule>>{
      std::make_shared<nn::Linear>(3, hidden, gen), std::make_shared<nn::Tanh>(),
      std::make_shared<nn::Linear>(hidden, 2, gen)});
}

void train_steps(nn::Module& model, optim::Adam& opt, int steps, uint64_t data_seed) {
  Generator gen(data_seed);
  for (int i = 0; i < steps; ++i) {
    Tensor x = randn({4, 3}, gen), y = randn({4, 2}, gen);
    opt.zero_grad();
    mse_loss(static_cast<nn::UnaryModule&>(model).forward(x), y).backward();
    opt.step();
  }
}

const std::string kConfig = R"({"hidden": 6, "act": "tanh"})";

}  // namespace

TEST(Checkpoint, ResumingGivesIdenticalTraining) {
  TempDir dir;
  auto a = make_mlp(1);
  optim::AdamW opt_a(a->parameters(), {1e-2});
  train_steps(*a, opt_a, 3, 100);
  io::CheckpointMeta meta{"mlp", kConfig, 3, {{"note", "unit test"}}};
  const std::string path = dir.file("ckpt.safetensors");
  io::save_checkpoint(path, *a, meta, &opt_a);
  EXPECT_FALSE(fs::exists(path + ".tmp"));

  auto b = make_mlp(2);  // different init: everything must come from the file
  optim::AdamW opt_b(b->parameters(), {1e-2});
  const io::CheckpointMeta got = io::load_checkpoint(path, *b, "mlp", R"({"act":"tanh","hidden":6})", &opt_b);
  EXPECT_EQ(got.step, 3);
  EXPECT_EQ(got.extra.at("note"), "unit test");
  EXPECT_EQ(opt_b.steps(), opt_a.steps());

  train_steps(*a, opt_a, 2, 200);
  train_steps(*b, opt_b, 2, 200);
  const auto sa = a->state_dict(), sb = b->state_dict();
  ASSERT_EQ(sa.size(), sb.size());
  for (size_t i = 0; i < sa.size(); ++i) EXPECT_EQ(sa[i].second.to_vector(), sb[i].second.to_vector()) << sa[i].first;
}

TEST(Checkpoint, FileLayoutAndMetadata) {
  TempDir dir;
  auto m = make_mlp(1);
  optim::Adam opt(m->parameters());
  train_steps(*m, opt, 1, 5);
  const std::string path = dir.file("c.safetensors");
  io::save_checkpoint(path, *m, {"mlp", kConfig, 1, {}}, &opt);
  const io::SafetensorsFile f = io::read_safetensors(path);
  EXPECT_TRUE(f.contains("0.weight"));
  EXPECT_TRUE(f.contains("optimizer.exp_avg.2.bias"));
  EXPECT_EQ(f.get_i64("optimizer.step.0.weight"), (std::vector<int64_t>{1}));
  EXPECT_EQ(f.metadata.at("ipress.schema_version"), std::to_string(io::kCheckpointSchemaVersion));
  EXPECT_EQ(f.metadata.at("ipress.version"), version_string());
  EXPECT_EQ(f.metadata.at("ipress.optimizer"), "adam");
  const io::CheckpointMeta meta = io::read_checkpoint_meta(path);
  EXPECT_EQ(meta.model_type, "mlp");
  EXPECT_EQ(meta.model_config, kConfig);
  // Model-only checkpoints load without an optimiser, and refuse to resume one.
  io::save_checkpoint(path, *m, {"mlp", kConfig, 1, {}});
  auto other = make_mlp(3);
  io::load_checkpoint(path, *other, "mlp", kConfig);
  EXPECT_EQ(other->state_dict()[0].second.to_vector(), m->state_dict()[0].second.to_vector());
  optim::Adam fresh(other->parameters());
  try {
    io::load_checkpoint(path, *other, "mlp", kConfig, &fresh);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("no optimizer state"), std::string::npos) << e.what();
  }
}

// Resuming (optimizer state) at another matmul precision than training started with is refused
// before anything is loaded; loading the weights alone (inference) is not.
TEST(Checkpoint, ResumingAtAnotherMatmulPrecisionIsRejected) {
  TempDir dir;
  auto m = make_mlp(1);
  optim::AdamW opt(m->parameters(), {1e-2});
  train_steps(*m, opt, 2, 100);
  const std::string path = dir.file("p.safetensors");
  io::save_checkpoint(path, *m, {"mlp", kConfig, 2, {}}, &opt);  // at highest
  auto fresh = make_mlp(2);
  optim::AdamW fresh_opt(fresh->parameters(), {1e-2});
  const std::vector<float> before = fresh->state_dict()[0].second.to_vector();
  {
    const kernels::MatmulPrecisionScope medium(kernels::MatmulPrecision::kMedium);
    try {
      io::load_checkpoint(path, *fresh, "mlp", kConfig, &fresh_opt);
      ADD_FAILURE() << "resumed at another precision";
    } catch (const Error& e) {
      const std::string msg = e.what();
      EXPECT_NE(msg.find(path), std::string::npos) << msg;
      EXPECT_NE(msg.find("started at --matmul-precision highest, resuming at medium"), std::string::npos)
          << msg;
    }
    EXPECT_EQ(fresh->state_dict()[0].second.to_vector(), before);
    EXPECT_NO_THROW(io::load_checkpoint(path, *fresh, "mlp", kConfig));
  }
  EXPECT_NO_THROW(io::load_checkpoint(path, *fresh, "mlp", kConfig, &fresh_opt));
}

// Likewise the convolution algorithm: a run started with the direct products (gemm) does not
// resume under Winograd; the file records which one made it; "winograd" (session 28's files, F(2x2)
// alone) resumes under winograd-2x2 only; files from before it was recorded resume under any.
TEST(Checkpoint, ResumingAtAnotherConvAlgorithmIsRejected) {
  TempDir dir;
  auto m = make_mlp(1);
  optim::AdamW opt(m->parameters(), {1e-2});
  train_steps(*m, opt, 2, 100);
  const std::string path = dir.file("g.safetensors");
  {
    const kernels::ConvAlgorithmScope gemm(kernels::ConvAlgorithm::kGemm);
    io::save_checkpoint(path, *m, {"mlp", kConfig, 2, {}}, &opt);
  }
  EXPECT_EQ(io::read_safetensors(path).metadata.at("ipress.conv_algorithm"), "gemm");
  auto fresh = make_mlp(2);
  optim::AdamW fresh_opt(fresh->parameters(), {1e-2});
  const std::vector<float> before = fresh->state_dict()[0].second.to_vector();
  try {
    io::load_checkpoint(path, *fresh, "mlp", kConfig, &fresh_opt);
    ADD_FAILURE() << "resumed with another convolution algorithm";
  } catch (const Error& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find(path), std::string::npos) << msg;
    EXPECT_NE(msg.find("started at --conv-algorithm gemm, resuming at winograd-4x4"), std::string::npos) << msg;
  }
  EXPECT_EQ(fresh->state_dict()[0].second.to_vector(), before);
  EXPECT_NO_THROW(io::load_checkpoint(path, *fresh, "mlp", kConfig));  // inference: either
  {
    const kernels::ConvAlgorithmScope gemm(kernels::ConvAlgorithm::kGemm);
    EXPECT_NO_THROW(io::load_checkpoint(path, *fresh, "mlp", kConfig, &fresh_opt));
  }
  io::SafetensorsFile f = io::read_safetensors(path);
  f.metadata["ipress.conv_algorithm"] = "winograd";
  io::write_safetensors(path, f);
  EXPECT_THROW(io::load_checkpoint(path, *fresh, "mlp", kConfig, &fresh_opt), Error);
  {
    const kernels::ConvAlgorithmScope two(kernels::ConvAlgorithm::kWinograd2x2);
    EXPECT_NO_THROW(io::load_checkpoint(path, *fresh, "mlp", kConfig, &fresh_opt));
  }
  // a file without the key (written before it existed) resumes
  f.metadata.erase("ipress.conv_algorithm");
  io::write_safetensors(path, f);
  auto third = make_mlp(3);
  optim::AdamW third_opt(third->parameters(), {1e-2});
  EXPECT_NO_THROW(io::load_checkpoint(path, *third, "mlp", kConfig, &third_opt));
}

TEST(Checkpoint, AnotherModelOrConfigIsRejectedClearly) {
  TempDir dir;
  auto m = make_mlp(1);
  const std::string path = dir.file("c.safetensors");
  io::save_checkpoint(path, *m, {"mlp", kConfig, 0, {}});
  auto expect_error = [&](nn::Module& target, const std::string& type, const std::string& cfg,
                          const std::string& fragment) {
    try {
      io::load_checkpoint(path, target, type, cfg);
      ADD_FAILURE() << "no error for " << type << " " << cfg;
    } catch (const Error& e) {
      const std::string msg = e.what();
      EXPECT_NE(msg.find(path), std::string::npos) << msg;
      EXPECT_NE(msg.find(fragment), std::string::npos) << msg;
    }
  };
  const std::vector<float> before = m->state_dict()[0].second.to_vector();
  expect_error(*m, "resnet18", kConfig, "holds model 'mlp'");
  expect_error(*m, "mlp", R"({"hidden": 8, "act": "tanh"})", "\"hidden\": 8");
  expect_error(*m, "mlp", "{not json", "not valid JSON");
  // Same type/config claimed but a different architecture: strict load names the keys.
  auto wider = make_mlp(1, 7);
  expect_error(*wider, "mlp", kConfig, "0.weight (expected (7,3), got (6,3))");
  EXPECT_EQ(m->state_dict()[0].second.to_vector(), before);

  // A plain safetensors file and a newer schema.
  io::SafetensorsFile plain;
  plain.add_f32("x", {1}, std::vector<float>{1.f});
  io::write_safetensors(path, plain);
  expect_error(*m, "mlp", kConfig, "not an ipress checkpoint");
  plain.metadata = {{"ipress.schema_version", "99"}, {"ipress.model_type", "mlp"},
                    {"ipress.model_config", kConfig}, {"ipress.step", "0"}};
  io::write_safetensors(path, plain);
  expect_error(*m, "mlp", kConfig, "schema version 99");
}

TEST(Checkpoint, PyTorchIntegerBuffersLoad) {
  // PyTorch stores num_batches_tracked as int64; named_tensors() widens it to float.
  io::SafetensorsFile f;
  f.add_f32("weight", {2}, std::vector<float>{2.f, 3.f});
  f.add_f32("bias", {2}, std::vector<float>{0.5f, 0.25f});
  f.add_f32("running_mean", {2}, std::vector<float>{0.f, 1.f});
  f.add_f32("running_var", {2}, std::vector<float>{1.f, 4.f});
  f.add_i64("num_batches_tracked", {}, {17});
  nn::BatchNorm2d bn(2);
  bn.load_state_dict(io::named_tensors(f));
  EXPECT_EQ(bn.num_batches_tracked.item(), 17.f);
  EXPECT_EQ(bn.running_var.to_vector(), (std::vector<float>{1.f, 4.f}));
}
