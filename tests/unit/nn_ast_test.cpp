// nn::AST and io::load_hf_ast on their own terms: presets and token counts (ast.md 2.1), HF
// state-dict names and the 86,594,063-parameter count of ast-base at 1024 x 128 / 527 classes,
// frequency-major token order, the key-bias gradient being 0 (softmax shift invariance), seeded
// determinism, config JSON round trip, and the import's rules and error messages.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <set>

#include "ipress/base/error.h"
#include "ipress/core/autograd.h"
#include "ipress/core/ops.h"
#include "ipress/io/ast_import.h"
#include "ipress/io/checkpoint.h"
#include "ipress/kernels/gemm.h"
#include "ipress/nn/ast.h"

namespace {
using namespace ipress;

nn::AstConfig small_config() {
  nn::AstConfig c;
  c.num_layers = 2, c.hidden_size = 16, c.num_heads = 2, c.max_length = 64, c.num_mel_bins = 32;
  c.num_classes = 3;
  return c;
}

std::string error_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

TEST(AstConfig, PresetsGiveThePapersTokenCounts) {
  auto base = nn::ast_preset("ast-base");
  EXPECT_EQ(base.f_dim(), 12);
  EXPECT_EQ(base.t_dim(), 29);
  EXPECT_EQ(base.num_tokens(), 350);
  EXPECT_EQ(base.num_layers, 12);
  EXPECT_EQ(base.hidden_size, 768);
  EXPECT_EQ(base.intermediate_size(), 3072);
  auto hf = nn::ast_preset("ast-base", 1024);
  EXPECT_EQ(hf.num_patches(), 1212);  // 12 x 101
  auto small = nn::ast_preset("ast-small");
  EXPECT_EQ(small.hidden_size, 384);
  EXPECT_EQ(small.num_heads, 6);
  EXPECT_EQ(small.num_tokens(), 350);
  auto tiny = nn::ast_preset("ast-tiny");
  EXPECT_EQ(tiny.f_dim(), 8);   // (128-16)/16+1
  EXPECT_EQ(tiny.t_dim(), 18);  // (298-16)/16+1
  EXPECT_EQ(tiny.num_tokens(), 146);
  EXPECT_EQ(tiny.layer_norm_eps, 1e-12f);
  EXPECT_NE(error_of([] { nn::ast_preset("ast-huge"); }).find("known: ast-base"), std::string::npos);
}

TEST(AstConfig, ValidatesAndRoundTripsJson) {
  nn::AstConfig c = small_config();
  c.layer_norm_eps = 1e-6f;
  EXPECT_EQ(nn::AstConfig::from_json(c.to_json()), c);
  nn::AstConfig bad = small_config();
  bad.num_heads = 3;
  EXPECT_NE(error_of([&] { bad.validate(); }).find("not divisible by num_heads 3"), std::string::npos);
  bad = small_config();
  bad.max_length = 10;
  EXPECT_NE(error_of([&] { bad.validate(); }).find("smaller than one 16x16 patch"), std::string::npos);
  EXPECT_NE(error_of([] { nn::AstConfig::from_json("{\"layers\":2}"); }).find("unknown key 'layers'"),
            std::string::npos);
}

TEST(Ast, BaseHasHuggingFaceNamesAndParameterCount) {
  Generator gen(0);
  nn::AST model(nn::ast_preset("ast-base", 1024, 128, 527), gen);
  const auto state = model.state_dict();
  EXPECT_EQ(state.size(), 203u);
  EXPECT_EQ(model.num_parameters(), 86594063);
  std::set<std::string> names;
  for (const auto& kv : state) names.insert(kv.first);
  const std::string p = nn::kAstPrefix;
  for (const std::string& n :
       {p + "embeddings.cls_token", p + "embeddings.distillation_token", p + "embeddings.position_embeddings",
        p + "embeddings.patch_embeddings.projection.weight", p + "encoder.layer.0.attention.attention.query.weight",
        p + "encoder.layer.11.attention.attention.value.bias", p + "encoder.layer.5.attention.output.dense.weight",
        p + "encoder.layer.3.intermediate.dense.weight", p + "encoder.layer.3.output.dense.bias",
        p + "encoder.layer.0.layernorm_before.weight", p + "encoder.layer.0.layernorm_after.bias",
        p + "layernorm.weight", std::string("classifier.layernorm.weight"), std::string("classifier.dense.weight")})
    EXPECT_TRUE(names.count(n)) << n;
  EXPECT_EQ(model.position_embeddings.shape(), Shape({1, 1214, 768}));
  EXPECT_EQ(model.head_dense->weight.shape(), Shape({527, 768}));
}

TEST(Ast, ForwardShapesAndInputErrors) {
  Generator gen(1);
  nn::AST model(small_config(), gen);  // 32 x 64: f 2, t 5
  Tensor x = randn({3, 64, 32}, gen);
  nn::AstOutput out = model.forward(x);
  EXPECT_EQ(out.hidden.shape(), Shape({3, 12, 16}));
  EXPECT_EQ(out.embedding.shape(), Shape({3, 16}));
  EXPECT_EQ(out.logits.shape(), Shape({3, 3}));
  // embedding is the mean of the cls and dist rows of hidden
  for (int64_t b = 0; b < 3; ++b)
    for (int64_t d = 0; d < 16; ++d)
      EXPECT_NEAR(out.embedding.at({b, d}), 0.5f * (out.hidden.at({b, 0, d}) + out.hidden.at({b, 1, d})), 1e-6);
  // PatchMax is the per-channel maximum over the patch rows (l >= 2) of hidden
  const Tensor patch_max = nn::ast_pooled(out, nn::AstPooling::PatchMax);
  ASSERT_EQ(patch_max.shape(), Shape({3, 16}));
  for (int64_t b = 0; b < 3; ++b)
    for (int64_t d = 0; d < 16; ++d) {
      float m = out.hidden.at({b, 2, d});
      for (int64_t l = 3; l < 12; ++l) m = std::max(m, out.hidden.at({b, l, d}));
      EXPECT_EQ(patch_max.at({b, d}), m);
    }
  const Tensor cls = nn::ast_pooled(out, nn::AstPooling::Cls);
  for (int64_t i = 0; i < 3 * 16; ++i) EXPECT_EQ(cls.data()[i], out.embedding.data()[i]);
  const std::string msg = error_of([&] { model.forward(randn({3, 32, 64}, gen)); });
  EXPECT_NE(msg.find("expected fbank (B, 64, 32)"), std::string::npos) << msg;
  EXPECT_NE(msg.find("(3,32,64)"), std::string::npos) << msg;
}

TEST(Ast, PoolingNamesRoundTripAndUnknownOnesAreListed) {
  for (nn::AstPooling p : {nn::AstPooling::Cls, nn::AstPooling::PatchMax})
    EXPECT_EQ(nn::parse_ast_pooling(nn::ast_pooling_name(p)), p);
  EXPECT_STREQ(nn::ast_pooling_name(nn::AstPooling::PatchMax), "patch-max");
  const std::string msg = error_of([] { nn::parse_ast_pooling("mean"); });
  EXPECT_NE(msg.find("'mean'"), std::string::npos) << msg;
  EXPECT_NE(msg.find("cls, patch-max"), std::string::npos) << msg;
}

// Token p = f * t_dim + t: a patch of ones at frequency row f, time column t of an otherwise zero
// input changes exactly token 2 + f * t_dim + t of the patch embedding.
TEST(Ast, TokensAreFrequencyMajor) {
  nn::AstConfig c = small_config();
  c.fstride = 16, c.tstride = 16;  // non-overlapping: f_dim 2, t_dim 4
  Generator gen(2);
  nn::AST model(c, gen);
  NoGradGuard ng;
  for (auto& layer : model.layers) {  // make the blocks identity: zero both residual branches
    layer->attention->output->weight.fill_(0.f);
    layer->attention->output->bias.fill_(0.f);
    layer->output->weight.fill_(0.f);
    layer->output->bias.fill_(0.f);
  }
  model.position_embeddings.fill_(0.f);
  model.patch_projection->bias.fill_(0.f);
  const int64_t f = 1, t = 2;
  Tensor x = zeros({1, 64, 32});  // (B, T, F)
  for (int64_t ti = 16 * t; ti < 16 * t + 16; ++ti)
    for (int64_t fi = 16 * f; fi < 16 * f + 16; ++fi) x.data()[ti * 32 + fi] = 1.f;
  Tensor h = model.encode(x);  // layernorm of tokens: zero tokens stay at the LN bias (0)
  for (int64_t tok = 2; tok < h.dim(1); ++tok) {
    double energy = 0;
    for (int64_t d = 0; d < 16; ++d) energy += std::fabs(h.at({0, tok, d}));
    if (tok == 2 + f * 4 + t)
      EXPECT_GT(energy, 1.0);
    else
      EXPECT_LT(energy, 1e-6) << tok;
  }
}

TEST(Ast, KeyBiasGradientIsZeroAndOthersAreNot) {
  Generator gen(3);
  nn::AST model(small_config(), gen);
  Tensor x = randn({2, 64, 32}, gen);
  nn::AstOutput out = model.forward(x);
  sum(mul(out.logits, out.logits)).backward();
  const auto& att = *model.layers[0]->attention;
  double key_bias = 0, query_bias = 0;
  for (float v : att.key->bias.grad().to_vector()) key_bias = std::max(key_bias, double(std::fabs(v)));
  for (float v : att.query->bias.grad().to_vector()) query_bias = std::max(query_bias, double(std::fabs(v)));
  EXPECT_GT(query_bias, 1e-4);
  EXPECT_LT(key_bias, 1e-5 * query_bias + 1e-9);
  for (const auto& kv : model.named_parameters()) EXPECT_TRUE(kv.second.grad().defined()) << kv.first;
}

TEST(Ast, SameSeedSameModelAndOutput) {
  Generator g1(7), g2(7);
  nn::AST a(small_config(), g1), b(small_config(), g2);
  Generator gx(9);
  Tensor x = randn({1, 64, 32}, gx);
  EXPECT_EQ(a.forward(x).logits.to_vector(), b.forward(x).logits.to_vector());
  EXPECT_EQ(a.position_embeddings.to_vector(), b.position_embeddings.to_vector());
}

// AstTokens::Summary (the last layer's queries, MLP and residuals for the cls and distillation
// rows alone) gives the embedding, the logits and every parameter gradient of the full forward
// bit for bit: on ast-tiny at the click detector's window and the quick preset's time stride 6
// (8 x 48 patches, 386 tokens) and a batch of 8, so that the products' row blocks, the attention's query blocks and the weight
// gradients' sums over 3088 rows are the ones finetune-ast runs.
TEST(Ast, SummaryTokensGiveTheBitsOfTheFullForward) {
  Generator gen(21);
  nn::AstConfig config = nn::ast_preset("ast-tiny", 298, 128, 1);
  config.tstride = 6;
  nn::AST model(config, gen);
  const Tensor x = randn({8, 298, 128}, gen);
  const Tensor y = randn({8, 1}, gen);
  auto run = [&](nn::AstTokens tokens) {
    model.zero_grad();
    nn::AstOutput out = model.forward(x, tokens);
    sum(mul(out.logits, y)).backward();
    std::vector<std::vector<float>> r = {out.embedding.to_vector(), out.logits.to_vector()};
    for (const auto& kv : model.named_parameters()) r.push_back(kv.second.grad().to_vector());
    return std::make_pair(r, out.hidden.shape());
  };
  const auto [all, all_shape] = run(nn::AstTokens::All);
  const auto [summary, summary_shape] = run(nn::AstTokens::Summary);
  EXPECT_EQ(all_shape, (Shape{8, 386, 192}));
  EXPECT_EQ(summary_shape, (Shape{8, 2, 192}));
  const auto names = model.named_parameters();
  ASSERT_EQ(all.size(), names.size() + 2);
  EXPECT_EQ(summary[0], all[0]) << "embedding";
  EXPECT_EQ(summary[1], all[1]) << "logits";
  for (size_t i = 0; i < names.size(); ++i) EXPECT_EQ(summary[i + 2], all[i + 2]) << names[i].first;
  // the gradients are not trivially equal: the last layer's MLP sees only the summary rows
  auto& last = *model.layers.back();
  double g = 0;
  for (float v : last.intermediate->weight.grad().to_vector()) g = std::max(g, double(std::fabs(v)));
  EXPECT_GT(g, 0.0);

  nn::AstOutput out = model.forward(x, nn::AstTokens::Summary);
  EXPECT_NE(error_of([&] { nn::ast_pooled(out, nn::AstPooling::PatchMax); }).find("patch tokens"), std::string::npos);
  EXPECT_EQ(nn::ast_pooled(out, nn::AstPooling::Cls).to_vector(), out.embedding.to_vector());
  EXPECT_NE(error_of([&] { last.forward_first(randn({2, 10, 192}, gen), 11); }).find("11 rows"), std::string::npos);
}

double relative_l2(const std::vector<float>& a, const std::vector<float>& b) {
  double d = 0, n = 0;
  for (size_t i = 0; i < a.size(); ++i) d += (double(a[i]) - b[i]) * (double(a[i]) - b[i]), n += double(b[i]) * b[i];
  return std::sqrt(d / n);
}

// kMedium (bfloat16 matrix products, float32 sums) against float32 on ast-tiny at 298 x 128:
// the embedding, logits and every parameter gradient stay within a few 1e-3 relative, and they
// do differ (the products really ran in bfloat16).
TEST(Ast, MediumMatmulPrecisionStaysCloseToFloat32) {
  if (!kernels::bf16_matmul_available()) GTEST_SKIP() << "this build has no AVX512_BF16";
  Generator gen(11);
  nn::AST model(nn::ast_preset("ast-tiny", 298, 128, 5), gen);
  const Tensor x = randn({2, 298, 128}, gen);
  auto run = [&](kernels::MatmulPrecision p) {
    const kernels::MatmulPrecisionScope scope(p);
    model.zero_grad();
    nn::AstOutput out = model.forward(x);
    sum(mul(out.logits, out.logits)).backward();
    std::vector<std::vector<float>> r = {out.embedding.to_vector(), out.logits.to_vector()};
    for (const auto& kv : model.named_parameters()) r.push_back(kv.second.grad().to_vector());
    return r;
  };
  const auto hi = run(kernels::MatmulPrecision::kHighest), med = run(kernels::MatmulPrecision::kMedium);
  const auto names = model.named_parameters();
  ASSERT_EQ(hi.size(), names.size() + 2);
  const double emb = relative_l2(med[0], hi[0]), logits = relative_l2(med[1], hi[1]);
  EXPECT_LT(emb, 2e-2);
  EXPECT_GT(emb, 1e-4);
  EXPECT_LT(logits, 2e-2);
  for (size_t i = 0; i < names.size(); ++i) {
    if (names[i].first.find("attention.key.bias") == std::string::npos) {  // 0 up to round-off
      EXPECT_LT(relative_l2(med[i + 2], hi[i + 2]), 5e-2) << names[i].first;
    }
  }
}

// ---- import -------------------------------------------------------------------------------

io::SafetensorsFile file_of(const nn::Module& m) {
  io::SafetensorsFile f;
  f.source = "test.safetensors";
  io::add_named_tensors(f, m.state_dict());
  return f;
}

TEST(AstImport, SameShapeLoadsEverythingExactly) {
  Generator g1(1), g2(2);
  nn::AST src(small_config(), g1), dst(small_config(), g2);
  auto rep = io::load_hf_ast(dst, file_of(src));
  EXPECT_FALSE(rep.position_embeddings_adapted);
  EXPECT_FALSE(rep.new_head);
  auto a = src.state_dict(), b = dst.state_dict();
  for (size_t i = 0; i < a.size(); ++i) EXPECT_EQ(a[i].second.to_vector(), b[i].second.to_vector()) << a[i].first;
}

// Closed-form check of the centre crop: the value at grid (d, f, t) encodes its coordinates.
TEST(AstImport, CentreCropTakesTheMiddleColumnsAndRows) {
  const int64_t D = 2, f0 = 12, t0 = 101, f1 = 5, t1 = 29;
  Tensor pos = empty({1, 2 + f0 * t0, D});
  float* p = pos.data();
  p[0] = -1, p[1] = -2, p[2] = -3, p[3] = -4;
  for (int64_t n = 0; n < f0 * t0; ++n)
    for (int64_t d = 0; d < D; ++d) p[(2 + n) * D + d] = float(d * 100000 + (n / t0) * 1000 + n % t0);
  Tensor out = io::adapt_position_embeddings(pos, f0, t0, f1, t1);
  ASSERT_EQ(out.shape(), Shape({1, 2 + f1 * t1, D}));
  EXPECT_EQ(out.at({0, 1, 1}), -4.f);
  for (int64_t f = 0; f < f1; ++f)
    for (int64_t t = 0; t < t1; ++t)
      for (int64_t d = 0; d < D; ++d)  // time 50 - 14 = 36.., frequency 6 - 2 = 4..
        ASSERT_EQ(out.at({0, 2 + f * t1 + t, d}), float(d * 100000 + (4 + f) * 1000 + 36 + t));
  // Same grid: unchanged; a wrong row count throws naming the grid.
  EXPECT_EQ(io::adapt_position_embeddings(pos, f0, t0, f0, t0).to_vector(), pos.to_vector());
  EXPECT_NE(error_of([&] { io::adapt_position_embeddings(pos, 12, 100, 5, 29); }).find("2 + 12*100"),
            std::string::npos);
}

TEST(AstImport, InfersTheGridFromTheRowCountOrConfigJson) {
  nn::AstConfig c = small_config();  // f 2, t 5
  nn::AstConfig longer = c;
  longer.max_length = 128;  // t 12
  Generator g1(1), g2(2);
  nn::AST src(longer, g1), dst(c, g2);
  auto rep = io::load_hf_ast(dst, file_of(src));  // 24 rows / f 2 -> t 12
  EXPECT_EQ(rep.source_f_dim, 2);
  EXPECT_EQ(rep.source_t_dim, 12);
  EXPECT_TRUE(rep.position_embeddings_adapted);
  EXPECT_EQ(dst.position_embeddings.to_vector(),
            io::adapt_position_embeddings(src.position_embeddings, 2, 12, 2, 5).to_vector());

  // config.json beside the file names the source size (HF's keys).
  const auto dir = std::filesystem::temp_directory_path() / "ipress_ast_import_test";
  std::filesystem::create_directories(dir);
  io::write_safetensors((dir / "model.safetensors").string(), file_of(src));
  {
    std::ofstream(dir / "config.json") << "{\"max_length\": 100, \"num_mel_bins\": 32}";  // t 9: 18 rows
  }
  const std::string msg = error_of([&] { io::load_hf_ast(dst, (dir / "model.safetensors").string()); });
  EXPECT_NE(msg.find("has 24 patch rows, but a checkpoint for 100 frames x 32 mel bins"), std::string::npos) << msg;
  {
    std::ofstream(dir / "config.json") << "{\"max_length\": 128, \"num_mel_bins\": 32, \"time_stride\": 10}";
  }
  rep = io::load_hf_ast(dst, (dir / "model.safetensors").string());
  EXPECT_EQ(rep.source_t_dim, 12);
  std::filesystem::remove_all(dir);
}

TEST(AstImport, HeadRulesAndStrictNames) {
  nn::AstConfig c = small_config();
  nn::AstConfig other = c;
  other.num_classes = 7;
  Generator g1(1), g2(2);
  nn::AST src(other, g1), dst(c, g2);
  io::AstImportOptions no_new;
  no_new.allow_new_head = false;
  EXPECT_NE(error_of([&] { io::load_hf_ast(dst, file_of(src), no_new); }).find("head has 7 classes, the model 3"),
            std::string::npos);
  auto rep = io::load_hf_ast(dst, file_of(src));
  EXPECT_TRUE(rep.new_head);
  EXPECT_EQ(rep.source_num_classes, 7);

  // ASTModel checkpoint: no prefix, no head.
  io::SafetensorsFile bare;
  bare.source = "astmodel.safetensors";
  for (const auto& kv : src.state_dict())
    if (kv.first.rfind("classifier.", 0) != 0) {
      nn::NamedTensors one{{kv.first.substr(std::string(nn::kAstPrefix).size()), kv.second}};
      io::add_named_tensors(bare, one);
    }
  rep = io::load_hf_ast(dst, bare);
  EXPECT_TRUE(rep.new_head);
  EXPECT_EQ(rep.source_num_classes, 0);
  EXPECT_EQ(dst.cls_token.to_vector(), src.cls_token.to_vector());

  // A renamed tensor: strict failure naming both keys, model untouched.
  io::SafetensorsFile broken = file_of(src);
  const std::string key = std::string(nn::kAstPrefix) + "encoder.layer.1.output.dense.bias";
  io::SafetensorsEntry e = broken.at(key);
  e.name = std::string(nn::kAstPrefix) + "encoder.layer.1.output.dense.biass";
  broken.add(e);
  io::SafetensorsFile renamed;
  renamed.source = "broken.safetensors";
  for (const auto& n : broken.names())
    if (n != key) renamed.add(broken.at(n));
  Generator g3(3);
  nn::AST fresh(c, g3);
  const auto before = fresh.state_dict();
  std::vector<std::vector<float>> values;
  for (const auto& kv : before) values.push_back(kv.second.to_vector());
  const std::string msg = error_of([&] { io::load_hf_ast(fresh, renamed); });
  EXPECT_NE(msg.find("broken.safetensors"), std::string::npos) << msg;
  EXPECT_NE(msg.find("missing 1 [" + key + "]"), std::string::npos) << msg;
  EXPECT_NE(msg.find("dense.biass"), std::string::npos) << msg;
  const auto after = fresh.state_dict();
  for (size_t i = 0; i < after.size(); ++i) EXPECT_EQ(after[i].second.to_vector(), values[i]) << after[i].first;

  // Wrong width: a clear message, not a crash.
  nn::AstConfig wide = c;
  wide.hidden_size = 32;
  Generator g4(4);
  nn::AST w(wide, g4);
  EXPECT_NE(error_of([&] { io::load_hf_ast(w, file_of(src)); }).find("expected (1, N, 32)"), std::string::npos);
}

}  // namespace
