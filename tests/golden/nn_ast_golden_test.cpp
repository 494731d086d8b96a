// nn::AST and io::load_hf_ast against the PyTorch reference of scripts/golden/models_ast.py
// (Hugging Face ASTForAudioClassification semantics and names): forward (embedding, logits, the
// cls/dist rows of the last hidden state) and one backward pass for ast-tiny and a 2-layer
// ast-base-width model (768, 12 heads, 350 tokens), and the position-embedding adaptation of the
// original AST code (1024-frame checkpoint loaded for 298 frames, and crop/interpolation cases).
//
// Weights and inputs are not stored: both sides generate them with the closed form documented in
// models_ast.py (golden::closed_form, tests/support/golden.h, is the same function), from the fixture's "spec" metadata.
// Tolerances: forward rtol 1e-4 + atol 1e-5; gradients rtol 1e-4 + atol 1e-4 * max|reference|
// (float32 on both sides, different summation orders); adaptation 1e-6 absolute.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <filesystem>
#include <map>
#include <nlohmann/json.hpp>
#include <string>

#include "ipress/core/autograd.h"
#include "ipress/core/ops.h"
#include "ipress/io/ast_import.h"
#include "ipress/io/checkpoint.h"
#include "ipress/nn/ast.h"
#include "support/golden.h"

namespace {
using namespace ipress;

using golden::closed_form;

struct Case {
  io::SafetensorsFile fixture;
  nn::AstConfig config;
  nlohmann::json spec;
  int64_t batch = 0;
};

Case load_case(const std::string& file) {
  Case c;
  c.fixture = golden::load_fixture(file);
  c.config = nn::AstConfig::from_json(c.fixture.metadata.at("config"));
  c.spec = nlohmann::json::parse(c.fixture.metadata.at("spec"));
  c.batch = std::stoll(c.fixture.metadata.at("batch"));
  return c;
}

Tensor spec_tensor(const Case& c, const std::string& name, const Shape& shape) {
  if (!c.spec.contains(name)) throw std::runtime_error("fixture spec has no entry for " + name);
  return closed_form(name, shape, c.spec[name][0].get<double>(), c.spec[name][1].get<double>());
}

std::shared_ptr<nn::AST> build_model(const Case& c) {
  Generator gen(1);
  auto model = std::make_shared<nn::AST>(c.config, gen);
  nn::NamedTensors state;
  for (const auto& kv : model->named_parameters())
    state.emplace_back(kv.first, spec_tensor(c, kv.first, kv.second.shape()));
  model->load_state_dict(state, true);
  // Every parameter of the reference has a spec, and nothing else but the 3 inputs.
  EXPECT_EQ(c.spec.size(), model->named_parameters().size() + 3);
  return model;
}

double max_abs(const Tensor& t) {
  double m = 0;
  for (float v : t.to_vector()) m = std::max(m, double(std::fabs(v)));
  return m;
}

void check_model(const std::string& file) {
  Case c = load_case(file);
  auto model = build_model(c);
  const std::string cls_name = std::string(nn::kAstPrefix) + "embeddings.cls_token";
  // The generator is the same as Python's, bit for bit.
  EXPECT_TRUE(golden::all_close(narrow(reshape(model->cls_token.detach(), {-1}), 0, 0, 16),
                                golden::tensor(c.fixture, "check.cls_token"), 0, 0));

  Tensor fbank = spec_tensor(c, "input.fbank", {c.batch, c.config.max_length, c.config.num_mel_bins});
  nn::AstOutput out = model->forward(fbank);
  EXPECT_TRUE(golden::all_close(out.embedding, golden::tensor(c.fixture, "embedding"), 1e-4, 1e-5));
  EXPECT_TRUE(golden::all_close(out.logits, golden::tensor(c.fixture, "logits"), 1e-4, 1e-5));
  EXPECT_TRUE(golden::all_close(narrow(out.hidden, 1, 0, 2).clone(), golden::tensor(c.fixture, "hidden_cls"), 1e-4,
                                1e-5));

  Tensor gl = spec_tensor(c, "upstream.logits", out.logits.shape());
  Tensor ge = spec_tensor(c, "upstream.embedding", out.embedding.shape());
  Tensor loss = add(sum(mul(out.logits, gl)), sum(mul(out.embedding, ge)));
  EXPECT_NEAR(loss.item(), golden::tensor(c.fixture, "loss").item(),
              1e-4 * std::fabs(golden::tensor(c.fixture, "loss").item()) + 1e-4);
  loss.backward();

  std::map<std::string, Tensor> params;
  for (const auto& kv : model->named_parameters()) params[kv.first] = kv.second;
  int checked = 0;
  for (const std::string& key : c.fixture.names()) {
    if (key.rfind("grad.", 0) != 0) continue;
    const std::string name = key.substr(5);
    ASSERT_TRUE(params.count(name)) << name;
    Tensor ref = golden::tensor(c.fixture, key);
    Tensor g = params[name].grad();
    ASSERT_TRUE(g.defined()) << name;
    if (ref.dim(0) != g.dim(0)) g = narrow(g, 0, 0, ref.dim(0)).clone();  // fixture keeps the first rows
    EXPECT_TRUE(golden::all_close(g, ref, 1e-4, 1e-4 * max_abs(ref))) << name;
    ++checked;
  }
  EXPECT_GE(checked, 10);
}

TEST(AstGolden, TinyForwardAndBackwardMatchPyTorch) { check_model("ast_tiny.safetensors"); }

TEST(AstGolden, TwoLayerBaseWidthForwardAndBackwardMatchPyTorch) { check_model("ast_base2.safetensors"); }

struct PosCase {
  int64_t src_frames, src_mel, dst_frames, dst_mel, f0, t0, f1, t1;
};

std::map<std::string, PosCase> pos_cases(const io::SafetensorsFile& f) {
  std::map<std::string, PosCase> out;
  const nlohmann::json j = nlohmann::json::parse(f.metadata.at("cases"));
  for (auto it = j.begin(); it != j.end(); ++it) {
    const auto& v = it.value();
    out[it.key()] = PosCase{v[0].get<int64_t>(), v[1].get<int64_t>(), v[2].get<int64_t>(), v[3].get<int64_t>(),
                            v[4].get<int64_t>(), v[5].get<int64_t>(), v[6].get<int64_t>(), v[7].get<int64_t>()};
  }
  return out;
}

TEST(AstGolden, PositionEmbeddingAdaptationMatchesOriginalCode) {
  auto f = golden::load_fixture("ast_posembed.safetensors");
  const int64_t D = std::stoll(f.metadata.at("dim"));
  const auto cases = pos_cases(f);
  ASSERT_EQ(cases.size(), 4u);
  for (const auto& [name, pc] : cases) {
    Tensor src = closed_form("pos." + name, {1, 2 + pc.f0 * pc.t0, D}, 0.5, 0.0);
    Tensor got = io::adapt_position_embeddings(src, pc.f0, pc.t0, pc.f1, pc.t1);
    EXPECT_TRUE(golden::all_close(got, golden::tensor(f, "adapted." + name), 0, 1e-6)) << name;
  }
}

// A checkpoint made at 1024 frames (12 x 101 patches, 527 classes) loaded into a 298-frame model
// (12 x 29) with 5 classes: position embeddings as the original code adapts them, everything else
// as stored, and a new seeded head.
TEST(AstGolden, CheckpointAt1024FramesLoadsFor298) {
  auto f = golden::load_fixture("ast_posembed.safetensors");
  const int64_t D = std::stoll(f.metadata.at("dim"));
  const PosCase pc = pos_cases(f).at("crop_time");
  ASSERT_EQ(pc.src_frames, 1024);
  ASSERT_EQ(pc.dst_frames, 298);

  nn::AstConfig src_cfg;
  src_cfg.num_layers = 1, src_cfg.hidden_size = D, src_cfg.num_heads = 2;
  src_cfg.max_length = 1024, src_cfg.num_mel_bins = 128, src_cfg.num_classes = 527;
  Generator g0(3);
  nn::AST source(src_cfg, g0);
  {
    NoGradGuard ng;
    source.position_embeddings.copy_(closed_form("pos.crop_time", {1, 2 + pc.f0 * pc.t0, D}, 0.5, 0.0));
  }
  io::SafetensorsFile file;
  file.source = "checkpoint-1024";
  io::add_named_tensors(file, source.state_dict());
  const auto path = std::filesystem::temp_directory_path() / "ipress_ast_golden_1024.safetensors";
  io::write_safetensors(path.string(), file);

  nn::AstConfig dst_cfg = src_cfg;
  dst_cfg.max_length = 298, dst_cfg.num_classes = 5;
  Generator g1(4);
  nn::AST model(dst_cfg, g1);
  io::AstImportOptions opt;
  opt.source_frames = 1024;
  opt.head_seed = 11;
  const io::AstImportReport rep = io::load_hf_ast(model, path.string(), opt);
  std::filesystem::remove(path);
  EXPECT_TRUE(rep.position_embeddings_adapted);
  EXPECT_TRUE(rep.new_head);
  EXPECT_EQ(rep.source_num_classes, 527);
  EXPECT_EQ(rep.source_f_dim, 12);
  EXPECT_EQ(rep.source_t_dim, 101);
  EXPECT_TRUE(golden::all_close(model.position_embeddings, golden::tensor(f, "adapted.crop_time"), 0, 1e-6));
  EXPECT_TRUE(golden::all_close(model.layers[0]->intermediate->weight, source.layers[0]->intermediate->weight, 0, 0));
  EXPECT_TRUE(golden::all_close(model.cls_token, source.cls_token, 0, 0));
  EXPECT_EQ(model.head_dense->weight.dim(0), 5);
  EXPECT_EQ(model.head_layernorm->weight.to_vector(), std::vector<float>(size_t(D), 1.f));
  // The new head is seeded: the same seed gives the same head.
  nn::AST again(dst_cfg, g1);
  io::load_hf_ast(again, file, opt);
  EXPECT_TRUE(golden::all_close(again.head_dense->weight, model.head_dense->weight, 0, 0));
}


// A checkpoint in Hugging Face's own layout (model.safetensors + config.json, made for 512 frames)
// written by scripts/make_golden.py: its architecture is read from config.json, it imports for 298
// frames (position embeddings adapted), and the embedding and logits match PyTorch's forward of
// the same adapted model (rtol 1e-4).
TEST(AstGolden, HuggingFaceCheckpointImportsAndMatchesPyTorch) {
  const std::filesystem::path dir = std::filesystem::path(IPRESS_FIXTURES_DIR) / "hf_ast_small";
  const std::string model_file = (dir / "model.safetensors").string();
  nn::AstConfig cfg;
  std::vector<std::string> names;
  ASSERT_TRUE(io::hf_model_config(model_file, 298, 128, cfg, &names));
  EXPECT_EQ(cfg.hidden_size, 32);
  EXPECT_EQ(cfg.num_layers, 2);
  EXPECT_EQ(cfg.num_heads, 2);
  EXPECT_EQ(cfg.mlp_ratio, 4);
  EXPECT_EQ(cfg.num_classes, 7);
  EXPECT_EQ(cfg.max_length, 298);
  ASSERT_EQ(names.size(), 7u);
  EXPECT_EQ(names[2], "Click");

  Generator gen(5);
  nn::AST model(cfg, gen);
  const io::AstImportReport rep = io::load_hf_ast(model, model_file);
  EXPECT_TRUE(rep.position_embeddings_adapted);
  EXPECT_FALSE(rep.new_head);
  EXPECT_EQ(rep.source_t_dim, 50);  // (512 - 16) / 10 + 1, from config.json's max_length
  const io::SafetensorsFile expected = golden::load_fixture("hf_ast_small/expected.safetensors");
  NoGradGuard ng;
  const nn::AstOutput out = model.forward(closed_form("input.fbank", {1, 298, 128}, 1.0, 0.0));
  EXPECT_TRUE(golden::all_close(out.embedding, golden::tensor(expected, "embedding"), 1e-4, 1e-5));
  EXPECT_TRUE(golden::all_close(out.logits, golden::tensor(expected, "logits"), 1e-4, 1e-5));
}

}  // namespace
