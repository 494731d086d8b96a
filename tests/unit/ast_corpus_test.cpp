// ast/corpus.h: determinism, balance, range and length, classes that differ spectrally, and the
// folder corpus (written WAVs read back, resampled and padded) with its errors.
#include "ipress/ast/corpus.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>

#include "ipress/audio/fbank.h"
#include "ipress/audio/microphone.h"
#include "ipress/audio/wav.h"
#include "ipress/base/error.h"

using namespace ipress;
using namespace ipress::audio;
using namespace ipress::ast;

TEST(Corpus, DeterministicBalancedAndInRange) {
  const int64_t nc = static_cast<int64_t>(corpus_classes().size());
  EXPECT_GE(nc, 12);
  CorpusOptions o;
  o.seed = 4;
  for (int64_t k = 0; k < nc; ++k) {
    const std::vector<float> a = corpus_clip(k, o), b = corpus_clip(k, o);
    ASSERT_EQ(a.size(), size_t(kCorpusClipSamples)) << corpus_classes()[k];
    EXPECT_EQ(a, b) << "clip " << k << " not reproducible";
    float peak = 0;
    double energy = 0;
    for (float v : a) { ASSERT_TRUE(std::isfinite(v)); peak = std::max(peak, std::abs(v)); energy += double(v) * v; }
    EXPECT_LT(peak, 1.0f) << corpus_classes()[k];
    EXPECT_GT(energy, 1e-3) << corpus_classes()[k] << " is silent";
    // Same class index k + nc, different stream: a different clip of the same class.
    EXPECT_NE(corpus_clip(k + nc, o), a);
  }
  CorpusOptions o2 = o;
  o2.seed = 5;
  EXPECT_NE(corpus_clip(3, o2), corpus_clip(3, o));
  EXPECT_THROW(synthesize(static_cast<int>(nc), 0, 0), Error);
  EXPECT_THROW(corpus_clip(-1, o), Error);
}

TEST(Corpus, MixturesAreReproducibleMultiLabelAndAddForegrounds) {
  const int nc = static_cast<int>(corpus_classes().size());
  CorpusOptions o;
  o.seed = 9;
  o.mix_probability = 1.0;  // always two foregrounds
  int foregrounds = 0;
  for (int64_t k = 0; k < 2 * nc; ++k) {
    const MixedClip a = corpus_mixture(k, o), b = corpus_mixture(k, o);
    EXPECT_EQ(a.samples, b.samples);
    EXPECT_EQ(a.labels, b.labels);
    ASSERT_EQ(a.samples.size(), size_t(kCorpusClipSamples));
    ASSERT_EQ(a.labels.size(), 3u) << "clip " << k;
    EXPECT_EQ(a.labels[0], k % nc);
    for (size_t i = 0; i < a.labels.size(); ++i) {
      EXPECT_GE(a.labels[i], 0);
      EXPECT_LT(a.labels[i], nc);
      for (size_t j = 0; j < i; ++j) EXPECT_NE(a.labels[i], a.labels[j]) << "a class twice in clip " << k;
    }
    foregrounds += static_cast<int>(a.labels.size()) - 1;
    float peak = 0;
    for (float v : a.samples) { ASSERT_TRUE(std::isfinite(v)); peak = std::max(peak, std::abs(v)); }
    EXPECT_LT(peak, 1.0f);
    // the same stream without foregrounds is another clip: the foregrounds are in it
    CorpusOptions none = o;
    none.mix_probability = 0;
    const MixedClip c = corpus_mixture(k, none);
    EXPECT_EQ(c.labels, std::vector<int>{static_cast<int>(k % nc)});
    EXPECT_NE(c.samples, a.samples);
  }
  EXPECT_EQ(foregrounds, 4 * nc);
  // At probability 0.5 about half the clips have a foreground (binomial, 200 clips: 100 +- 7).
  o.mix_probability = 0.5;
  int with = 0;
  for (int64_t k = 0; k < 200; ++k) with += corpus_mixture(k, o).labels.size() > 1 ? 1 : 0;
  EXPECT_GT(with, 70);
  EXPECT_LT(with, 130);
  EXPECT_THROW(corpus_mixture(-1, o), Error);
  EXPECT_THROW(synthesize_mixture(nc, 0, 0, o), Error);
}

TEST(Corpus, SharesNoParameterRangeWithTheCellsClickSounds) {
  // The generic encoder must not be taught the button: no damped-sinusoid family of the corpus may
  // reach into the frequency x decay box of any mode of any button type's click (each widened by
  // 3 of the per-press jitters the microphone draws, so it covers nearly every press).
  namespace fs = std::filesystem;
  struct Box {
    std::string what;
    double flo, fhi, dlo, dhi;
  };
  std::vector<Box> clicks;
  for (const auto& e : fs::directory_iterator(IPRESS_SOURCE_DIR "/datasets/buttons")) {
    if (e.path().extension() != ".json") continue;
    const audio::ClickSound s = audio::load_click_sound(e.path().string());
    for (const audio::ClickMode& m : s.modes)
      clicks.push_back({e.path().filename().string() + " mode " + std::to_string(int(m.freq_hz)) + " Hz",
                        m.freq_hz * (1 - 3 * s.freq_jitter), m.freq_hz * (1 + 3 * s.freq_jitter),
                        m.decay_s * (1 - 3 * s.decay_jitter), m.decay_s * (1 + 3 * s.decay_jitter)});
  }
  ASSERT_GE(clicks.size(), 8u);  // two button types, four modes each
  auto overlapped = [&](const ModalRange& r) {
    std::string hit;
    for (const Box& c : clicks)
      if (r.freq_lo_hz <= c.fhi && c.flo <= r.freq_hi_hz && r.decay_lo_s <= c.dhi && c.dlo <= r.decay_hi_s)
        hit += (hit.empty() ? "" : ", ") + c.what;
    return hit;
  };
  ASSERT_GE(corpus_modal_ranges().size(), 5u);
  for (const ModalRange& r : corpus_modal_ranges()) {
    ASSERT_LE(r.freq_lo_hz, r.freq_hi_hz) << r.name;
    ASSERT_LE(r.decay_lo_s, r.decay_hi_s) << r.name;
    EXPECT_EQ(overlapped(r), "") << r.name << " (" << r.freq_lo_hz << "-" << r.freq_hi_hz << " Hz, "
                                 << r.decay_lo_s * 1e3 << "-" << r.decay_hi_s * 1e3 << " ms) overlaps a click";
  }
  // The check has teeth: the corpus's clock ticks before this test (2-6 kHz, 1-4 ms) and its rain
  // drops (1.5-7 kHz, 2-10 ms) overlap both buttons.
  EXPECT_NE(overlapped({"old clock ticks", 2000, 6000, 0.001, 0.004}).find("tactile_12mm"), std::string::npos);
  EXPECT_NE(overlapped({"old rain", 1500, 7000, 0.002, 0.01}).find("arcade_24mm"), std::string::npos);
}

TEST(Corpus, ClassesDifferInTheirMeanSpectrum) {
  // Mean log-mel spectrum per class over 3 clips; nearest-centroid classification of 2 fresh clips
  // per class should beat chance by far (the classes are distinguishable, as a classifier needs).
  const int nc = static_cast<int>(corpus_classes().size());
  Fbank fb;
  auto profile = [&](const std::vector<float>& clip) {
    std::vector<float> f = fb.compute(clip);
    std::vector<double> p(128, 0.0), q(128, 0.0);
    const size_t frames = f.size() / 128;
    for (size_t t = 0; t < frames; ++t)
      for (int b = 0; b < 128; ++b) p[b] += f[t * 128 + b] / frames;
    // Add temporal variation (std of frame energy) as one more feature.
    double mean_e = 0, var_e = 0;
    std::vector<double> e(frames);
    for (size_t t = 0; t < frames; ++t) { for (int b = 0; b < 128; ++b) e[t] += f[t * 128 + b] / 128; mean_e += e[t] / frames; }
    for (size_t t = 0; t < frames; ++t) var_e += (e[t] - mean_e) * (e[t] - mean_e) / frames;
    double m = 0;
    for (double v : p) m += v / 128;
    for (double& v : p) v -= m;  // gain-invariant shape
    p.push_back(std::sqrt(var_e) * 4);
    return p;
  };
  std::vector<std::vector<double>> centroid(nc);
  for (int c = 0; c < nc; ++c)
    for (int k = 0; k < 3; ++k) {
      auto p = profile(synthesize(c, 1, static_cast<uint64_t>(k)));
      if (centroid[c].empty()) centroid[c].assign(p.size(), 0.0);
      for (size_t i = 0; i < p.size(); ++i) centroid[c][i] += p[i] / 3;
    }
  int correct = 0, total = 0;
  for (int c = 0; c < nc; ++c)
    for (int k = 10; k < 12; ++k) {
      auto p = profile(synthesize(c, 1, static_cast<uint64_t>(k)));
      int best = 0;
      double bd = 1e300;
      for (int j = 0; j < nc; ++j) {
        double d = 0;
        for (size_t i = 0; i < p.size(); ++i) d += (p[i] - centroid[j][i]) * (p[i] - centroid[j][i]);
        if (d < bd) { bd = d; best = j; }
      }
      correct += best == c;
      ++total;
    }
  EXPECT_GT(double(correct) / total, 3.0 / nc) << correct << "/" << total;
}

TEST(Corpus, FolderCorpusReadsClassesResamplesAndPads) {
  namespace fs = std::filesystem;
  const fs::path dir = fs::temp_directory_path() / ("ipress_corpus_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir / "b_dog");
  fs::create_directories(dir / "a_bell");
  std::vector<float> tone(44100);
  for (size_t i = 0; i < tone.size(); ++i) tone[i] = 0.5f * std::sin(2 * 3.14159265f * 440.0f * i / 44100.0f);
  write_wav((dir / "a_bell" / "1.wav").string(), tone, 44100.0);
  write_wav((dir / "b_dog" / "1.wav").string(), std::vector<float>(64000, 0.25f), 16000.0);
  write_wav((dir / "b_dog" / "2.wav").string(), std::vector<float>(100, 0.25f), 16000.0);
  FolderCorpus c = load_folder_corpus(dir.string());
  EXPECT_EQ(c.classes, (std::vector<std::string>{"a_bell", "b_dog"}));
  ASSERT_EQ(c.clips.size(), 3u);
  EXPECT_EQ(c.labels, (std::vector<int>{0, 1, 1}));
  for (const auto& clip : c.clips) EXPECT_EQ(clip.size(), size_t(kCorpusClipSamples));
  // 1 s of 44.1 kHz -> 16000 samples of tone, then zeros.
  EXPECT_GT(std::abs(c.clips[0][8000]) + std::abs(c.clips[0][8010]), 0.1f);
  EXPECT_EQ(c.clips[0][20000], 0.0f);
  EXPECT_EQ(c.clips[2][99], 0.25f);
  EXPECT_EQ(c.clips[2][100], 0.0f);
  fs::create_directories(dir / "c_empty");
  EXPECT_THROW(load_folder_corpus(dir.string()), Error);
  EXPECT_THROW(load_folder_corpus((dir / "missing").string()), Error);
  fs::remove_all(dir);
}
