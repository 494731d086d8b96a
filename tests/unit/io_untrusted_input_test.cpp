// Files from elsewhere (checkpoints, stage records): what the readers do with contents the fuzz
// targets (tests/fuzz/) and a reading of the loaders found mishandled. Every case: an
// ipress::Error naming the file (or, for stage records, a record that reads as empty) instead of a
// foreign exception, a crash or an allocation sized by the file.
#include <gtest/gtest.h>
#include <hdf5.h>

#include <filesystem>
#include <limits>

#include "ipress/ast/click_detector.h"
#include "ipress/base/error.h"
#include "ipress/base/rng.h"
#include "ipress/core/allocator.h"
#include "ipress/data/hdf5.h"
#include "ipress/diffusion/policy.h"
#include "ipress/io/checkpoint.h"
#include "ipress/io/safetensors.h"
#include "ipress/nn/ast.h"
#include "ipress/pipeline/pipeline.h"
#include "support/error_of.h"
#include "support/temp_dir.h"

using namespace ipress;
using ipress::testing::error_of;
using ipress::testing::TempDir;

namespace {

// Rewrites one metadata entry of a safetensors file in place.
void set_metadata(const std::string& path, const std::string& key, const std::string& value) {
  io::SafetensorsFile f = io::read_safetensors(path);
  f.metadata[key] = value;
  io::write_safetensors(path, f);
}

std::string tiny_policy_file(const TempDir& dir) {
  diffusion::PolicyConfig c = diffusion::preset_config("quick", diffusion::Strategy::Oracle, 20, 24, 0);
  c.encoder = "tiny";
  c.feature_dim = 8;
  c.down_dims = {16, 32};
  c.step_embed_dim = 16;
  Generator g(1);
  diffusion::DiffusionPolicy policy(c, g);
  io::CheckpointMeta meta;
  meta.model_type = diffusion::kPolicyModelType;
  meta.model_config = c.to_json();
  const std::string path = dir.file("policy.safetensors");
  io::save_checkpoint(path, policy, meta);
  return path;
}

std::string tiny_ast_file(const TempDir& dir) {
  nn::AstConfig c;
  c.num_layers = 1;
  c.hidden_size = 16;
  c.num_heads = 2;
  c.num_classes = 1;
  Generator g(2);
  nn::AST model(c, g);
  const std::string path = dir.file("ast.safetensors");
  ast::save_ast_checkpoint(path, model, audio::NormStats{}, "click", {"click"}, 3);
  return path;
}

}  // namespace

TEST(UntrustedInput, AllocationBudgetRefusesWhatPassesItAndNests) {
  {
    AllocationBudget outer(1 << 20);
    Tensor a = zeros({1000});  // 4 KB
    {
      AllocationBudget inner(1024);
      EXPECT_THROW(zeros({1000}), AllocationBudgetExceeded);
    }
    Tensor b = zeros({1000});  // the outer budget applies again, with its own count
    EXPECT_THROW(zeros({1 << 20}), AllocationBudgetExceeded);
  }
  Tensor big = zeros({1 << 20});  // no budget: anything
  EXPECT_EQ(big.numel(), 1 << 20);
}

TEST(UntrustedInput, APolicyConfigClaimingAHugeModelIsRefusedBeforeAllocating) {
  TempDir dir;
  const std::string path = tiny_policy_file(dir);
  ASSERT_NO_THROW(diffusion::load_policy(path));
  diffusion::PolicyConfig c = diffusion::PolicyConfig::from_json(io::read_checkpoint_meta(path).model_config);
  c.down_dims = {16, 1 << 16};  // a U-Net of ~2^32 weights
  set_metadata(path, "ipress.model_config", c.to_json());
  const std::string e = error_of([&] { diffusion::load_policy(path); });
  EXPECT_NE(e.find(path), std::string::npos) << e;
  EXPECT_NE(e.find("needs more memory than its weights"), std::string::npos) << e;
}

TEST(UntrustedInput, APolicyConfigThatDoesNotParseNamesTheFile) {
  TempDir dir;
  const std::string path = tiny_policy_file(dir);
  set_metadata(path, "ipress.model_config", R"({"strategy": "oracle"})");
  const std::string e = error_of([&] { diffusion::load_policy(path); });
  EXPECT_EQ(e.rfind(path + ": ", 0), 0u) << e;
}

TEST(UntrustedInput, AstCheckpointMetadataThatIsNotANumberOrAListNamesTheFile) {
  TempDir dir;
  const std::string path = tiny_ast_file(dir);
  ASSERT_NO_THROW(ast::load_ast_checkpoint(path));
  for (const auto& [key, value, says] :
       std::vector<std::tuple<std::string, std::string, std::string>>{{"audio.norm_mean", "abc", "not a finite number"},
                                                                       {"audio.norm_mean", "1e99", "not a finite number"},
                                                                       {"audio.norm_std", "0", "must be > 0"},
                                                                       {"ast.classes", "[1, 2]", "not a JSON list of names"},
                                                                       {"ast.classes", "{oops", "not a JSON list of names"}}) {
    const std::string copy = dir.file("ast_" + std::to_string(std::hash<std::string>()(value)) + ".safetensors");
    std::filesystem::copy_file(path, copy, std::filesystem::copy_options::overwrite_existing);
    set_metadata(copy, key, value);
    const std::string e = error_of([&] { ast::load_ast_checkpoint(copy); });
    EXPECT_NE(e.find(copy), std::string::npos) << key << "=" << value << ": " << e;
    EXPECT_NE(e.find(says), std::string::npos) << key << "=" << value << ": " << e;
  }
}

TEST(UntrustedInput, AstConfigClaimingAHugeModelIsRefusedBeforeAllocating) {
  TempDir dir;
  const std::string path = tiny_ast_file(dir);
  nn::AstConfig c = nn::AstConfig::from_json(io::read_checkpoint_meta(path).model_config);
  c.hidden_size = 1 << 14;
  c.num_heads = 1;
  c.num_layers = 64;  // 64 x 12 x 2^28 floats
  set_metadata(path, "ipress.model_config", c.to_json());
  const std::string e = error_of([&] { ast::load_ast_checkpoint(path); });
  EXPECT_NE(e.find(path), std::string::npos) << e;
  EXPECT_NE(e.find("needs more memory than its weights"), std::string::npos) << e;
}

TEST(UntrustedInput, StageRecordsOfAnyShapeReadAsEmptyInsteadOfThrowing) {
  using pipeline::parse_stage_record;
  const pipeline::StageRecord ok =
      parse_stage_record(R"({"state": "done", "fingerprint": "ab12", "settings": {"b": 1, "a": [2]}})");
  EXPECT_EQ(ok.state, "done");
  EXPECT_EQ(ok.fingerprint, "ab12");
  EXPECT_EQ(ok.settings, R"({"a":[2],"b":1})");
  for (const char* text : {"", "[]", "42", "\"done\"", "{\"state\": 5, \"fingerprint\": [1]}", "{\"state\": null}",
                           "{\"state\": \"done\"", "\xff\xfe"}) {
    const pipeline::StageRecord r = parse_stage_record(text);
    EXPECT_EQ(r.state, "") << text;
    EXPECT_EQ(r.fingerprint, "") << text;
  }
  // Raw bytes of invalid UTF-8 inside a string: not JSON (nlohmann's lexer checks UTF-8), so empty.
  const pipeline::StageRecord bad = parse_stage_record("{\"state\": \"done\", \"settings\": {\"x\": \"\xc3\x28\"}}");
  EXPECT_EQ(bad.state, "");
  EXPECT_EQ(bad.settings, "");
}

// A chunked dataset whose dataspace claims 2^40 floats with no chunk written: a legal HDF5 file of
// a few KB (reads give the fill value) that would make a reader allocate 4 TiB.
TEST(UntrustedInput, AnHdf5DatasetLargerThanItsFileCouldHoldIsRefusedBeforeAllocating) {
  TempDir dir;
  const std::string path = dir.file("huge.h5");
  {
    const hid_t f = H5Fcreate(path.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
    const hsize_t dims[1] = {hsize_t{1} << 40}, chunk[1] = {1024};
    const hid_t space = H5Screate_simple(1, dims, nullptr);
    const hid_t dcpl = H5Pcreate(H5P_DATASET_CREATE);
    H5Pset_chunk(dcpl, 1, chunk);
    const hid_t d = H5Dcreate2(f, "big", H5T_IEEE_F32LE, space, H5P_DEFAULT, dcpl, H5P_DEFAULT);
    ASSERT_GE(d, 0);
    H5Dclose(d);
    H5Pclose(dcpl);
    H5Sclose(space);
    H5Fclose(f);
  }
  ASSERT_LT(std::filesystem::file_size(path), 100000u);
  const data::h5::File f = data::h5::File::open(path);
  const data::h5::Dataset d = f.open_dataset("big");
  std::string e = error_of([&] { (void)d.read<float>(); });
  EXPECT_NE(e.find("more than its file"), std::string::npos) << e;
  EXPECT_NE(e.find(path), std::string::npos) << e;
  e = error_of([&] { (void)d.read_rows<float>(0, hsize_t{1} << 39); });
  EXPECT_NE(e.find("more than its file"), std::string::npos) << e;
  // a row range whose end wraps past 2^64 is out of range, not a tiny read
  e = error_of([&] { (void)d.read_rows<float>(std::numeric_limits<uint64_t>::max(), 2); });
  EXPECT_NE(e.find("out of range"), std::string::npos) << e;
  EXPECT_EQ(d.read_rows<float>(5, 3), std::vector<float>(3, 0.f));  // a small read of it still works
}

// fuzz_configs: a policy config whose down_dims hold a float such as 3.7e60 made nlohmann's
// get<int64_t> convert out of range (undefined behaviour); an AST config's layer_norm_eps beyond
// float's range likewise.
TEST(UntrustedInput, ConfigIntegersThatAreFloatsOrHugeAreErrors) {
  diffusion::PolicyConfig c = diffusion::preset_config("quick", diffusion::Strategy::Oracle, 20, 24, 0);
  std::string text = c.to_json();
  const std::string dims = "\"down_dims\":[64,128,256]";
  ASSERT_NE(text.find(dims), std::string::npos) << text;
  for (const char* bad : {"\"down_dims\":[64,3.7e60,256]", "\"down_dims\":[64,18446744073709551615,256]",
                          "\"down_dims\":64"}) {
    std::string t = text;
    t.replace(t.find(dims), dims.size(), bad);
    const std::string e = error_of([&] { diffusion::PolicyConfig::from_json(t); });
    EXPECT_NE(e.find("'down_dims' must be a list of integers"), std::string::npos) << bad << ": " << e;
  }
  std::string t = text;
  t.replace(t.find("\"horizon\":16"), 12, "\"horizon\":16.5");
  EXPECT_NE(error_of([&] { diffusion::PolicyConfig::from_json(t); }).find("'horizon' must be an integer"), std::string::npos);
  EXPECT_NE(error_of([] { nn::AstConfig::from_json(R"({"layer_norm_eps": 1e300})"); }).find("finite float"),
            std::string::npos);
}
