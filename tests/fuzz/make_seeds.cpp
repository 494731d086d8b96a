// Writes the binary seed corpora of the fuzz targets into <dir>/<target>/: small valid files of
// every kind a target reads, made by the library's own writers so that they follow the current
// schema (the text seeds are committed under tests/fuzz/corpus/). Usage: fuzz_make_seeds DIR
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>

#include "ipress/ast/click_detector.h"
#include "ipress/audio/wav.h"
#include "ipress/base/error.h"
#include "ipress/base/rng.h"
#include "ipress/data/dataset.h"
#include "ipress/data/feature_cache.h"
#include "ipress/diffusion/policy.h"
#include "ipress/io/checkpoint.h"
#include "ipress/io/safetensors.h"
#include "ipress/nn/ast.h"
#include "unit/data_test_episode.h"

namespace fs = std::filesystem;
using namespace ipress;

namespace {

// A synthetic episode with a short microphone track (no pre-roll), so the seed stays small.
data::EpisodeRecord small_episode(uint64_t seed, int64_t index) {
  data::EpisodeRecord r = testing_support::synthetic_episode(seed, index);
  r.mic.erase(r.mic.begin(), r.mic.begin() + r.mic_preroll_samples);
  r.mic_preroll_samples = 0;
  return r;
}

void write_episodes(const std::string& path, data::EpisodeKind kind, int n) {
  data::DatasetInfo info;
  info.kind = kind;
  info.env_json = R"({"button_type": "tactile_12mm"})";
  std::vector<data::EpisodeRecord> eps;
  for (int i = 0; i < n; ++i) eps.push_back(small_episode(100 + i, i));
  data::write_dataset_file(path, info, eps);
}

nn::AstConfig tiny_ast() {
  nn::AstConfig c;
  c.num_layers = 1;
  c.hidden_size = 16;
  c.num_heads = 2;
  c.num_classes = 1;
  return c;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: %s DIR\n", argv[0]);
    return 2;
  }
  const fs::path dir = argv[1];
  try {
    for (const char* t : {"safetensors", "checkpoint", "hf_import", "wav", "dataset", "feature_cache"})
      fs::create_directories(dir / t);
    auto fresh = [](const fs::path& p) {
      fs::remove(p);
      return p.string();
    };

    // safetensors: every dtype, metadata, a zero-size tensor.
    io::SafetensorsFile st;
    st.metadata = {{"format", "pt"}, {"note", "seed"}};
    st.add_f32("a.weight", {2, 3}, std::vector<float>{1, 2, 3, 4, 5, 6});
    st.add_i64("b.count", {2}, {7, -1});
    st.add({"c.half", io::DType::F16, {2}, {0x00, 0x3c, 0x00, 0xc0}});
    st.add({"d.bf16", io::DType::BF16, {1, 2}, {0x80, 0x3f, 0x00, 0x40}});
    st.add({"e.bytes", io::DType::U8, {3}, {1, 2, 3}});
    st.add({"f.empty", io::DType::F32, {0, 4}, {}});
    io::write_safetensors(fresh(dir / "safetensors/mixed.safetensors"), st);

    // checkpoint: a tiny policy (the tests' encoder) and a tiny click AST.
    Generator g(3);
    diffusion::PolicyConfig pc = diffusion::preset_config("quick", diffusion::Strategy::DeepFusionLogits, 16, 16, 1);
    pc.encoder = "tiny";
    pc.feature_dim = 8;
    pc.down_dims = {8, 16};
    pc.step_embed_dim = 8;
    diffusion::DiffusionPolicy policy(pc, g);
    io::CheckpointMeta meta;
    meta.model_type = "diffusion_policy";
    meta.model_config = pc.to_json();
    meta.extra = {{"strategy", "deep-fusion-logits"}, {"weights", "ema"}};
    io::save_checkpoint(fresh(dir / "checkpoint/policy.safetensors"), policy, meta);
    nn::AST ast(tiny_ast(), g);
    ast::save_ast_checkpoint(fresh(dir / "checkpoint/ast_click.safetensors"), ast, audio::NormStats{}, "click",
                               {"click"}, 5);

    // hf_import: the fuzz target's model (1 layer, 16 wide, 64 x 32 input, 3 classes) under
    // Hugging Face's names, with and without the classifier.
    nn::AstConfig hc = tiny_ast();
    hc.max_length = 64;
    hc.num_mel_bins = 32;
    hc.num_classes = 3;
    nn::AST hf(hc, g);
    io::SafetensorsFile with_head, body_only;
    io::add_named_tensors(with_head, hf.state_dict());
    io::write_safetensors(fresh(dir / "hf_import/model.safetensors"), with_head);
    for (const auto& [name, t] : hf.state_dict())
      if (name.rfind("classifier", 0) != 0) io::add_named_tensors(body_only, {{name, t}});
    io::write_safetensors(fresh(dir / "hf_import/body.safetensors"), body_only);

    // wav: the three formats ipress writes, and a stereo file.
    std::vector<float> tone(160);
    for (size_t i = 0; i < tone.size(); ++i) tone[i] = 0.5f * std::sin(0.3f * float(i));
    audio::write_wav(fresh(dir / "wav/pcm16.wav"), tone, 16000, audio::WavFormat::Pcm16);
    audio::write_wav(fresh(dir / "wav/pcm24.wav"), tone, 48000, audio::WavFormat::Pcm24);
    audio::write_wav(fresh(dir / "wav/float.wav"), tone, 8000, audio::WavFormat::Float32);
    audio::write_wav(fresh(dir / "wav/stereo.wav"), tone.data(), tone.size() / 2, 2, 16000, audio::WavFormat::Pcm16);

    // dataset: demonstrations and rollouts.
    write_episodes(fresh(dir / "dataset/demos.h5"), data::EpisodeKind::Demos, 2);
    write_episodes(fresh(dir / "dataset/rollouts.h5"), data::EpisodeKind::Rollouts, 1);

    // feature_cache: the cache of the demos under the tiny AST, from made-up window outputs.
    const std::string demos = (dir / "dataset/demos.h5").string();
    data::DatasetReader reader(demos);
    data::WindowOutputs rows;
    rows.n = reader.info().total;
    rows.dim = 4;
    rows.classes = 1;
    for (int64_t i = 0; i < rows.n * rows.dim; ++i) rows.embedding.push_back(float(i % 7) - 3.f);
    for (int64_t i = 0; i < rows.n * rows.dim; ++i) rows.patch_max.push_back(float(i % 5));
    for (int64_t i = 0; i < rows.n; ++i) rows.logits.push_back(i % 3 ? -2.f : 2.f);
    write_feature_cache(fresh(dir / "feature_cache/features.h5"), reader, (dir / "checkpoint/ast_click.safetensors").string(),
                        "click", 0.5, rows);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "fuzz_make_seeds: %s\n", e.what());
    return 1;
  }
  return 0;
}
