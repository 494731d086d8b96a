// Kaldi fbank and AST's pad/crop/normalise against torchaudio (fixtures from scripts/golden/audio.py).
// Tolerances:
//   - against torchaudio's code run entirely in float64 (the rounding-free reference), with this
//     Fbank's double mel weights: 1e-5 absolute on every log-mel value (1e-4 is the requirement;
//     the fixture stores float32, so ~1e-6 is the floor);
//   - against torchaudio's float32 run (AST's actual path), default config (float32 mel weights as
//     torchaudio): 1e-4 absolute on values within 50 dB of their frame's maximum, 2e-2 on all
//     values (torchaudio's float32 FFT is that far from exact arithmetic on bins far below the
//     peak; the fixture metadata records the measured gap);
//   - mel weights: float32 rounding like torchaudio's, up to 1 ulp of a mel value apart (~1.1e-5);
//   - pad/crop/normalise on the same fbank values: 1e-6 (float32 rounding).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>

#include "ipress/audio/ast_input.h"
#include "ipress/audio/fbank.h"
#include "ipress/io/safetensors.h"

namespace ipress::audio {
namespace {

io::SafetensorsFile fixture(const std::string& name) {
  return io::read_safetensors(std::string(IPRESS_FIXTURES_DIR) + "/" + name + ".safetensors");
}

double max_abs_diff(const std::vector<float>& a, const std::vector<float>& b) {
  double m = 0;
  for (size_t i = 0; i < std::min(a.size(), b.size()); ++i) m = std::max(m, std::abs(static_cast<double>(a[i]) - b[i]));
  return m;
}

class FbankGolden : public ::testing::TestWithParam<std::string> {};

TEST_P(FbankGolden, MatchesTorchaudioFloat64) {
  const std::vector<float> input = fixture("audio_fbank_" + GetParam()).get_f32("input").values;
  const io::FloatArray reference = fixture("audio_fbank_" + GetParam() + "_f64").get_f32("fbank");
  FbankConfig config;
  config.torchaudio_mel_rounding = false;
  const Fbank fb(config);
  const std::vector<float> out = fb.compute(input);
  ASSERT_EQ(reference.shape.size(), 2u);
  ASSERT_EQ(fb.num_frames(static_cast<int64_t>(input.size())), reference.shape[0]);
  ASSERT_EQ(reference.shape[1], 128);
  ASSERT_EQ(out.size(), reference.values.size());
  const double err = max_abs_diff(out, reference.values);
  EXPECT_LT(err, 1e-5);
  std::printf("%s: %lld x 128, max |diff| vs torchaudio float64 %.3g\n", GetParam().c_str(),
              static_cast<long long>(reference.shape[0]), err);
}

TEST_P(FbankGolden, MatchesTorchaudioFloat32) {
  const io::SafetensorsFile f = fixture("audio_fbank_" + GetParam());
  const std::vector<float> input = f.get_f32("input").values;
  const io::FloatArray fast = f.get_f32("fbank");
  const io::FloatArray exact = fixture("audio_fbank_" + GetParam() + "_f64").get_f32("fbank");
  const std::vector<float> out = Fbank().compute(input);
  ASSERT_EQ(out.size(), fast.values.size());
  // Per frame, values within 50 dB (ln 10^5 in natural-log units) of the frame's maximum.
  const int bins = 128;
  const int64_t frames = fast.shape[0];
  double err_near = 0, err_all = 0, torch_gap = 0;
  for (int64_t t = 0; t < frames; ++t) {
    const float* row = exact.values.data() + t * bins;
    const float peak = *std::max_element(row, row + bins);
    for (int b = 0; b < bins; ++b) {
      const size_t i = static_cast<size_t>(t) * bins + b;
      const double d = std::abs(static_cast<double>(out[i]) - fast.values[i]);
      err_all = std::max(err_all, d);
      torch_gap = std::max(torch_gap, std::abs(static_cast<double>(fast.values[i]) - exact.values[i]));
      if (row[b] > peak - 5 * std::log(10.0)) err_near = std::max(err_near, d);
    }
  }
  EXPECT_LT(err_near, 1e-4) << "within 50 dB of the frame peak";
  EXPECT_LT(err_all, 2e-2) << "all values";
  std::printf("%s: max |diff| vs torchaudio float32 %.3g (within 50 dB of the frame peak), %.3g (all); "
              "torchaudio float32 vs float64 %.3g\n", GetParam().c_str(), err_near, err_all, torch_gap);
}

INSTANTIATE_TEST_SUITE_P(Signals, FbankGolden, ::testing::Values("noise_3s", "clicks_3s", "sweep_3s", "sweep_odd"));

TEST(FbankGolden, ThreeSecondsGive298Frames) {
  EXPECT_EQ(Fbank().num_frames(48000), 298);
  EXPECT_EQ(Fbank().num_frames(164080), 1024);
}

TEST(FbankGolden, MelBankMatchesTorchaudio) {
  const io::FloatArray banks = fixture("audio_mel_banks").get_f32("mel_banks");
  ASSERT_EQ(banks.shape, (std::vector<int64_t>{128, 256}));
  for (const bool torchaudio_rounding : {true, false}) {
    FbankConfig config;
    config.torchaudio_mel_rounding = torchaudio_rounding;
    const std::vector<float> dense = Fbank(config).mel_weights();  // 128 x 257 (Nyquist column 0)
    double err = 0;
    int support_mismatch = 0, off_by_more_than_1e6 = 0;
    for (int b = 0; b < 128; ++b) {
      EXPECT_EQ(dense[b * 257 + 256], 0.0f);
      for (int k = 0; k < 256; ++k) {
        const float mine = dense[b * 257 + k], theirs = banks.values[b * 256 + k];
        const double d = std::abs(static_cast<double>(mine) - theirs);
        err = std::max(err, d);
        off_by_more_than_1e6 += d > 1e-6;
        support_mismatch += (mine > 0) != (theirs > 0);
      }
    }
    // 1 ulp of a float32 mel value near 2800 is 2.4e-4 mel, i.e. 1.1e-5 of a 21.77-mel triangle side.
    EXPECT_LT(err, 2e-5);
    EXPECT_EQ(support_mismatch, 0);
    // With torchaudio's rounding only the few bins where torch's vectorised logf and libm's differ
    // by an ulp disagree; with double weights most bins carry torchaudio's float32 rounding.
    if (torchaudio_rounding) {
      EXPECT_LE(off_by_more_than_1e6, 8);
    }
    std::printf("mel weights (%s): max |diff| %.3g, %d of 32768 weights off by > 1e-6\n",
                torchaudio_rounding ? "float32 like torchaudio" : "double", err, off_by_more_than_1e6);
  }
  // Kaldi's quirk at 128 bins / 512 points: filter 3 covers no FFT bin, so its output is the floor.
  const std::vector<float> dense = Fbank().mel_weights();
  for (int k = 0; k < 257; ++k) EXPECT_EQ(dense[3 * 257 + k], 0.0f);
}

TEST(FbankGolden, PadCropNormaliseMatchAstDataloader) {
  const io::SafetensorsFile f = fixture("audio_fbank_sweep_odd");
  const io::FloatArray fbank = f.get_f32("fbank");  // 121 frames, torchaudio's
  ASSERT_EQ(fbank.shape, (std::vector<int64_t>{121, 128}));
  for (const auto& [name, target] : std::vector<std::pair<std::string, int>>{{"ast_pad160", 160}, {"ast_crop64", 64}}) {
    const io::FloatArray expected = f.get_f32(name);
    ASSERT_EQ(expected.shape, (std::vector<int64_t>{target, 128}));
    std::vector<float> x = pad_or_crop(fbank.values, 128, target);
    normalise(x);  // AudioSet statistics
    EXPECT_LT(max_abs_diff(x, expected.values), 1e-6) << name;
    if (target == 160) {
      // Padded rows: zeros in the log domain, hence (0 - mean) / (2 std) = 0.467032 everywhere.
      EXPECT_NEAR(x[150 * 128 + 5], 0.467032, 1e-6);
      EXPECT_NEAR(expected.values[150 * 128 + 5], 0.467032, 1e-6);
    }
  }
}

}  // namespace
}  // namespace ipress::audio
