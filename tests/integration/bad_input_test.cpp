// The bad-input table (bench/RESULTS.md, "Bad input"): kinds of bad input across the subcommands,
// each run through the ipress binary. Every case must end with exit code 1 (bad input, including
// option values out of range) or 2 (a command line CLI11 cannot parse: unknown option, a value of
// the wrong type, a value outside an option's fixed set), never a signal or CLI11's own codes; one
// message naming the file or the option; and nothing at the output path. The test prints the
// table's rows (case, exit code, message).
#include <gtest/gtest.h>
#include <hdf5.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <string>
#include <vector>

#include "ipress/data/dataset.h"
#include "ipress/io/safetensors.h"
#include "support/run_command.h"
#include "support/temp_dir.h"
#include "unit/data_test_episode.h"

namespace fs = std::filesystem;
using namespace ipress;
using ipress::testing::ipress_binary;
using ipress::testing::run_command;
using ipress::testing::TempDir;

namespace {

void write_bytes(const std::string& path, const std::string& bytes) {
  std::ofstream f(path, std::ios::binary | std::ios::trunc);
  f.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

std::string read_bytes(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
}

// A synthetic episode tiled to T = 20 steps, long enough for the policy's 16-step horizon (so
// that train-policy's own checks, not the horizon, meet the bad content).
data::EpisodeRecord long_episode(uint64_t seed, int64_t index) {
  data::EpisodeRecord r = testing_support::synthetic_episode(seed, index);
  const size_t T0 = r.actions.size(), T = 20, px = r.wrist_rgb.size() / T0, ft = r.wrench.size() / T0;
  const size_t hop = (r.mic.size() - static_cast<size_t>(r.mic_preroll_samples)) / T0;
  for (size_t t = T0; t < T; ++t) {
    r.actions.push_back(r.actions[t % T0]);
    r.eef_pos.push_back(r.eef_pos[t % T0]);
    r.button_state.push_back(r.button_state[T0 - 1]);
    r.wrist_rgb.insert(r.wrist_rgb.end(), r.wrist_rgb.begin(), r.wrist_rgb.begin() + static_cast<std::ptrdiff_t>(px));
    r.wrench.insert(r.wrench.end(), r.wrench.begin(), r.wrench.begin() + static_cast<std::ptrdiff_t>(ft));
    r.mic.insert(r.mic.end(), r.mic.begin(), r.mic.begin() + static_cast<std::ptrdiff_t>(hop));
  }
  return r;
}

void write_demos(const std::string& path, data::EpisodeKind kind = data::EpisodeKind::Demos) {
  data::DatasetInfo info;
  info.kind = kind;
  info.env_json = R"({"button_type": "tactile_12mm"})";
  std::vector<data::EpisodeRecord> eps;
  for (int i = 0; i < 3; ++i) eps.push_back(long_episode(300 + i, i));
  data::write_dataset_file(path, info, eps);
}

// A copy of `src` at `dst`, then `edit(file id)` through HDF5's C API.
template <class Edit>
void edited_copy(const std::string& src, const std::string& dst, Edit edit) {
  fs::copy_file(src, dst, fs::copy_options::overwrite_existing);
  const hid_t f = H5Fopen(dst.c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
  ASSERT_GE(f, 0);
  edit(f);
  H5Fclose(f);
}

void write_float_dataset(hid_t f, const char* path, const std::vector<hsize_t>& dims, float value) {
  H5Ldelete(f, path, H5P_DEFAULT);
  size_t n = 1;
  for (hsize_t d : dims) n *= d;
  std::vector<float> v(n, value);
  const hid_t space = H5Screate_simple(static_cast<int>(dims.size()), dims.data(), nullptr);
  const hid_t d = H5Dcreate2(f, path, H5T_IEEE_F32LE, space, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
  H5Dwrite(d, H5T_NATIVE_FLOAT, H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data());
  H5Dclose(d);
  H5Sclose(space);
}

void set_string_attr(hid_t f, const char* object, const char* name, const std::string& value) {
  const hid_t o = H5Oopen(f, object, H5P_DEFAULT);
  if (H5Aexists(o, name) > 0) H5Adelete(o, name);
  const hid_t t = H5Tcopy(H5T_C_S1);
  H5Tset_size(t, H5T_VARIABLE);
  const hid_t s = H5Screate(H5S_SCALAR);
  const hid_t a = H5Acreate2(o, name, t, s, H5P_DEFAULT, H5P_DEFAULT);
  const char* p = value.c_str();
  H5Awrite(a, t, &p);
  H5Aclose(a);
  H5Sclose(s);
  H5Tclose(t);
  H5Oclose(o);
}

void set_int_attr(hid_t f, const char* object, const char* name, int64_t value) {
  const hid_t o = H5Oopen(f, object, H5P_DEFAULT);
  if (H5Aexists(o, name) > 0) H5Adelete(o, name);
  const hid_t s = H5Screate(H5S_SCALAR);
  const hid_t a = H5Acreate2(o, name, H5T_STD_I64LE, s, H5P_DEFAULT, H5P_DEFAULT);
  H5Awrite(a, H5T_NATIVE_INT64, &value);
  H5Aclose(a);
  H5Sclose(s);
  H5Oclose(o);
}

// safetensors bytes: 8-byte little-endian header length, then the header text, then data.
std::string safetensors_bytes(const std::string& header, const std::string& data, uint64_t claimed_len = 0) {
  const uint64_t n = claimed_len ? claimed_len : header.size();
  std::string out(8, '\0');
  for (int i = 0; i < 8; ++i) out[static_cast<size_t>(i)] = static_cast<char>((n >> (8 * i)) & 0xff);
  return out + header + data;
}

// A RIFF/WAVE header for 16-bit mono PCM with the given rate and data-chunk size, then `samples`.
std::string wav_bytes(uint32_t rate, uint32_t data_size, size_t samples) {
  auto u32 = [](uint32_t v) { return std::string{char(v & 0xff), char((v >> 8) & 0xff), char((v >> 16) & 0xff), char(v >> 24)}; };
  auto u16 = [](uint16_t v) { return std::string{char(v & 0xff), char(v >> 8)}; };
  std::string fmt = u16(1) + u16(1) + u32(rate) + u32(rate * 2) + u16(2) + u16(16);
  return "RIFF" + u32(36 + data_size) + "WAVE" + "fmt " + u32(16) + fmt + "data" + u32(data_size) +
         std::string(samples * 2, '\x01');
}

struct Case {
  std::string what;     // the kind of bad input
  std::string args;     // ipress arguments
  int exit_code;        // 1 or 2
  std::string names;    // what the message must contain (the file or the option)
  std::string out;      // an output path that must not exist afterwards ("" = none)
};

}  // namespace

TEST(BadInput, EveryKindGetsOneClearMessageAnExitCodeAndNoOutput) {
  TempDir dir;
  auto p = [&](const std::string& name) { return dir.file(name); };
  const std::string demos = p("demos.h5"), rollouts = p("rollouts.h5");
  write_demos(demos);
  write_demos(rollouts, data::EpisodeKind::Rollouts);
  const std::string split = p("split.h5");  // with a validation split, which finetune-ast needs
  {
    data::DatasetInfo info;
    info.env_json = R"({"button_type": "tactile_12mm"})";
    std::vector<data::EpisodeRecord> eps;
    for (int i = 0; i < 4; ++i) eps.push_back(testing_support::synthetic_episode(400 + i, i));
    data::write_dataset_file(split, info, eps, 0.5, 1);
  }

  // Files.
  write_bytes(p("empty.h5"), "");
  std::string noise(4096, '\0');
  for (size_t i = 0; i < noise.size(); ++i) noise[i] = static_cast<char>((i * 2654435761u) >> 13);
  write_bytes(p("random.h5"), noise);
  const std::string whole = read_bytes(demos);
  write_bytes(p("truncated.h5"), whole.substr(0, whole.size() / 2));
  {  // a valid HDF5 file that is not an ipress one
    const hid_t f = H5Fcreate(p("foreign.h5").c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
    H5Gclose(H5Gcreate2(f, "x", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT));
    H5Fclose(f);
  }
  edited_copy(demos, p("no_actions.h5"), [](hid_t f) { H5Ldelete(f, "/data/demo_0/actions", H5P_DEFAULT); });
  edited_copy(demos, p("nan_actions.h5"), [](hid_t f) {
    write_float_dataset(f, "/data/demo_1/actions", {20, 3}, std::numeric_limits<float>::quiet_NaN());
  });
  edited_copy(demos, p("short_images.h5"), [](hid_t f) {
    H5Ldelete(f, "/data/demo_0/obs/wrist_rgb", H5P_DEFAULT);
    const hsize_t dims[4] = {2, 8, 12, 3};
    std::vector<uint8_t> px(2 * 8 * 12 * 3, 7);
    const hid_t s = H5Screate_simple(4, dims, nullptr);
    const hid_t d = H5Dcreate2(f, "/data/demo_0/obs/wrist_rgb", H5T_STD_U8LE, s, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
    H5Dwrite(d, H5T_NATIVE_UINT8, H5S_ALL, H5S_ALL, H5P_DEFAULT, px.data());
    H5Dclose(d);
    H5Sclose(s);
  });
  edited_copy(demos, p("lying_samples.h5"), [](hid_t f) { set_int_attr(f, "/data/demo_0", "num_samples", 999); });
  edited_copy(demos, p("env_not_json.h5"), [](hid_t f) { set_string_attr(f, "/data", "env", "{not json"); });
  edited_copy(demos, p("int_actions.h5"), [](hid_t f) {
    H5Ldelete(f, "/data/demo_2/actions", H5P_DEFAULT);
    const hsize_t dims[2] = {20, 3};
    std::vector<int32_t> v(60, 1);
    const hid_t s = H5Screate_simple(2, dims, nullptr);
    const hid_t d = H5Dcreate2(f, "/data/demo_2/actions", H5T_STD_I32LE, s, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
    H5Dwrite(d, H5T_NATIVE_INT32, H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data());
    H5Dclose(d);
    H5Sclose(s);
  });
  edited_copy(demos, p("schema9.h5"), [](hid_t f) { set_int_attr(f, "/data", "schema_version", 9); });

  // safetensors.
  const std::string f32_header = R"({"w":{"dtype":"F32","shape":[2],"data_offsets":[0,8]}})";
  write_bytes(p("huge_header.safetensors"), safetensors_bytes("{}", "", uint64_t{1} << 62));
  write_bytes(p("header_past_end.safetensors"), safetensors_bytes("{}", "", 4096));
  write_bytes(p("header_not_json.safetensors"), safetensors_bytes("{oops", ""));
  write_bytes(p("offset_past_end.safetensors"),
              safetensors_bytes(R"({"w":{"dtype":"F32","shape":[2],"data_offsets":[0,64]}})", std::string(8, '\0')));
  write_bytes(p("overlap.safetensors"),
              safetensors_bytes(R"({"a":{"dtype":"F32","shape":[2],"data_offsets":[0,8]},"b":{"dtype":"F32","shape":[2],"data_offsets":[4,12]}})",
                                std::string(12, '\0')));
  write_bytes(p("unknown_dtype.safetensors"),
              safetensors_bytes(R"({"w":{"dtype":"F8","shape":[2],"data_offsets":[0,2]}})", std::string(2, '\0')));
  write_bytes(p("negative_shape.safetensors"),
              safetensors_bytes(R"({"w":{"dtype":"F32","shape":[-2],"data_offsets":[0,8]}})", std::string(8, '\0')));
  write_bytes(p("size_mismatch.safetensors"),
              safetensors_bytes(R"({"w":{"dtype":"F32","shape":[3],"data_offsets":[0,8]}})", std::string(8, '\0')));
  write_bytes(p("not_a_checkpoint.safetensors"), safetensors_bytes(f32_header, std::string(8, '\0')));

  // WAV.
  write_bytes(p("zero_rate.wav"), wav_bytes(0, 200, 100));
  write_bytes(p("lying_size.wav"), wav_bytes(16000, 1 << 30, 100));
  write_bytes(p("text.wav"), "this is not a sound file\n");

  const std::string B = ipress_binary();
  const std::vector<Case> cases = {
      // missing, empty, truncated, random, foreign files
      {"missing file", "inspect " + p("nope.h5"), 1, p("nope.h5"), ""},
      {"empty file", "inspect " + p("empty.h5"), 1, p("empty.h5"), ""},
      {"random bytes", "inspect " + p("random.h5"), 1, p("random.h5"), ""},
      {"truncated HDF5", "inspect " + p("truncated.h5"), 1, p("truncated.h5"), ""},
      {"HDF5 that is not ipress's", "inspect " + p("foreign.h5"), 1, p("foreign.h5"), ""},
      {"a WAV as a dataset", "inspect " + p("zero_rate.wav"), 1, p("zero_rate.wav"), ""},
      {"a checkpoint as a dataset", "train-policy --data " + p("huge_header.safetensors") +
                                        " --strategy oracle --steps 1 --out " + p("o1.safetensors"),
       1, p("huge_header.safetensors"), p("o1.safetensors")},
      // HDF5 content
      {"dataset missing", "inspect " + p("no_actions.h5"), 1, "actions", ""},
      {"NaN actions", "train-policy --data " + p("nan_actions.h5") + " --strategy oracle --steps 1 --out " +
                          p("o2.safetensors"),
       1, p("nan_actions.h5"), p("o2.safetensors")},
      {"image stack shorter than the actions", "train-policy --data " + p("short_images.h5") +
                                                   " --strategy oracle --steps 1 --out " + p("o3.safetensors"),
       1, p("short_images.h5"), p("o3.safetensors")},
      {"lying num_samples attribute", "inspect " + p("lying_samples.h5"), 1, p("lying_samples.h5"), ""},
      {"env attribute not JSON", "inspect " + p("env_not_json.h5"), 1, p("env_not_json.h5"), ""},
      {"wrong dtype (int32 actions)", "inspect " + p("int_actions.h5"), 1, p("int_actions.h5"), ""},
      {"unknown schema version", "inspect " + p("schema9.h5"), 1, p("schema9.h5"), ""},
      {"rollouts where demonstrations belong", "wasserstein-report --expert " + rollouts + " --eval " + rollouts +
                                                   " --out " + p("rep1"),
       1, rollouts, p("rep1/report.md")},
      // safetensors
      {"huge header length", "evaluate --policy " + p("huge_header.safetensors") + " --rollouts 1 --out " + p("e1.h5"),
       1, p("huge_header.safetensors"), p("e1.h5")},
      {"header past the end", "evaluate --policy " + p("header_past_end.safetensors") + " --rollouts 1 --out " +
                                  p("e2.h5"),
       1, p("header_past_end.safetensors"), p("e2.h5")},
      {"header not JSON", "evaluate --policy " + p("header_not_json.safetensors") + " --rollouts 1 --out " + p("e3.h5"),
       1, p("header_not_json.safetensors"), p("e3.h5")},
      {"offsets past the end", "evaluate --policy " + p("offset_past_end.safetensors") + " --rollouts 1 --out " +
                                   p("e4.h5"),
       1, p("offset_past_end.safetensors"), p("e4.h5")},
      {"overlapping tensors", "evaluate --policy " + p("overlap.safetensors") + " --rollouts 1 --out " + p("e5.h5"), 1,
       p("overlap.safetensors"), p("e5.h5")},
      {"unknown dtype", "evaluate --policy " + p("unknown_dtype.safetensors") + " --rollouts 1 --out " + p("e6.h5"), 1,
       p("unknown_dtype.safetensors"), p("e6.h5")},
      {"negative shape", "evaluate --policy " + p("negative_shape.safetensors") + " --rollouts 1 --out " + p("e7.h5"),
       1, p("negative_shape.safetensors"), p("e7.h5")},
      {"shape and offsets disagree", "evaluate --policy " + p("size_mismatch.safetensors") + " --rollouts 1 --out " +
                                         p("e8.h5"),
       1, p("size_mismatch.safetensors"), p("e8.h5")},
      {"safetensors that is no ipress checkpoint", "evaluate --policy " + p("not_a_checkpoint.safetensors") +
                                                        " --rollouts 1 --out " + p("e9.h5"),
       1, p("not_a_checkpoint.safetensors"), p("e9.h5")},
      {"a dataset as an AST", "features --data " + demos + " --ast " + demos + " --out " + p("f1.h5"), 1, demos,
       p("f1.h5")},
      {"a bad checkpoint as fine-tuning init", "finetune-ast --data " + split + " --init " + p("overlap.safetensors") +
                                                   " --out " + p("a1.safetensors"),
       1, p("overlap.safetensors"), p("a1.safetensors")},
      // WAV
      {"WAV with zero sample rate", "spectrogram " + p("zero_rate.wav") + " --out " + p("s1.h5"), 1, p("zero_rate.wav"),
       p("s1.h5")},
      {"WAV whose data size lies", "spectrogram " + p("lying_size.wav") + " --out " + p("s2.h5"), 1, p("lying_size.wav"),
       p("s2.h5")},
      {"text as WAV", "spectrogram " + p("text.wav") + " --out " + p("s3.h5"), 1, p("text.wav"), p("s3.h5")},
      // options out of range (exit 1, the option named)
      {"negative episode count", "collect --episodes -1 --out " + p("c1.h5"), 1, "--episodes", p("c1.h5")},
      {"valid fraction above 1", "collect --episodes 2 --valid-fraction 2 --out " + p("c3.h5"), 1, "--valid-fraction",
       p("c3.h5")},
      {"zero rollouts", "evaluate --expert --rollouts 0 --out " + p("e10.h5"), 1, "--rollouts", p("e10.h5")},
      {"zero training steps", "train-policy --data " + demos + " --strategy oracle --steps 0 --out " +
                                  p("o4.safetensors"),
       1, "--steps", p("o4.safetensors")},
      {"negative learning rate", "train-policy --data " + demos + " --strategy oracle --steps 1 --lr -1 --out " +
                                     p("o5.safetensors"),
       1, "--lr", p("o5.safetensors")},
      {"zero study seeds", "pipeline --preset micro --seeds 0 --out " + p("run1"), 1, "--seeds", p("run1/run.json")},
      {"mix probability outside [0, 1]", "pretrain-ast --preset ast-tiny --steps 1 --mix 1.5 --out " +
                                             p("g1.safetensors"),
       1, "--mix", p("g1.safetensors")},
      // conflicting options
      {"DDPM with DDIM steps", "evaluate --policy " + p("o1.safetensors") + " --rollouts 1 --ddpm --inference-steps 4 --out " + p("e11.h5"), 1,
       "--inference-steps", p("e11.h5")},
      {"a pooling for a strategy without embeddings", "train-policy --data " + demos +
                                                           " --strategy oracle --steps 1 --ast-pooling patch-max --out " +
                                                           p("o6.safetensors"),
       1, "--ast-pooling", p("o6.safetensors")},
      // malformed command lines (exit 2, CLI11's message)
      {"unknown option", "collect --episodes 1 --frobnicate --out " + p("c4.h5"), 2, "--frobnicate", p("c4.h5")},
      {"number that is not a number", "collect --episodes abc --out " + p("c5.h5"), 2, "--episodes", p("c5.h5")},
      {"image size not HxW", "collect --episodes 1 --image-size 12 --out " + p("c2.h5"), 2, "--image-size", p("c2.h5")},
      {"missing required option", "collect --out " + p("c6.h5"), 2, "--episodes", p("c6.h5")},
      {"value outside an option's set", "train-policy --data " + demos + " --strategy oracle --ast-pooling mean --out " +
                                            p("o7.safetensors"),
       2, "--ast-pooling", p("o7.safetensors")},
      {"unknown matmul precision", "--matmul-precision bf16 inspect " + demos, 2, "--matmul-precision", ""},
      {"unknown convolution algorithm", "--conv-algorithm fft inspect " + demos, 2, "--conv-algorithm", ""},
      {"unknown subcommand", "frobnicate", 2, "frobnicate", ""},
  };
  ASSERT_GE(cases.size(), 40u);
  std::printf("| bad input | command | exit | message |\n|---|---|---:|---|\n");
  for (const Case& c : cases) {
    const auto r = run_command(B + " " + c.args);
    std::string msg = r.output;
    while (!msg.empty() && (msg.back() == '\n' || msg.back() == ' ')) msg.pop_back();
    EXPECT_EQ(r.exit_code, c.exit_code) << c.what << ": " << c.args << "\n" << r.output;
    EXPECT_NE(r.output.find(c.names), std::string::npos) << c.what << ": the message does not name '" << c.names
                                                          << "'\n" << r.output;
    if (!c.out.empty()) EXPECT_FALSE(fs::exists(c.out)) << c.what << ": left " << c.out;
    // The message (CLI11's first line for a malformed command line; ours is one line).
    std::string shown = msg.substr(0, msg.find('\n'));
    const std::string root = dir.path.string() + "/";
    for (size_t k; (k = shown.find(root)) != std::string::npos;) shown.replace(k, root.size(), "");
    std::string cmd = c.args;
    for (size_t k; (k = cmd.find(root)) != std::string::npos;) cmd.replace(k, root.size(), "");
    std::printf("| %s | `ipress %s` | %d | %s |\n", c.what.c_str(), cmd.c_str(), r.exit_code, shown.c_str());
  }
}
