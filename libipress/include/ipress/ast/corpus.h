#pragma once
// A procedural generic sound-event corpus (the stand-in for AudioSet in `ipress pretrain-ast`):
// 3-s clips at 16 kHz (48000 samples, floats in [-1, 1)) of classes that are NOT the cell's button:
// tones, harmonic tones, up/down chirps, white/pink/brown noise bursts, modal impacts of wood,
// metal and glass, engine/motor hums, rain textures, formant (vowel-like) sequences, clock ticks
// and keyboard-like typing clicks. Each clip has 1-4 events of its class at random times, a random
// gain, and a pink-noise background at a random SNR (snr_db_min..snr_db_max).
// Clip k of a corpus has class k mod num_classes (balanced) and is drawn from
// Generator::derive(seed, k): the same (seed, k) always gives the same samples, whatever the order.
// from_folder: ESC-50-style DIR/<class>/*.wav (sorted class and file names), mono channel 0,
// resampled to 16 kHz, cropped or zero-padded to 3 s. Errors (ipress::Error): a folder without
// class subfolders or a class without WAV files, an unknown class index.
// Generic means generic: the corpus shares no code with the cell's sound synthesis
// (sim/microphone.cpp; this file includes nothing from sim/) and none of its parameter ranges. Every
// damped sinusoid it draws comes from one of corpus_modal_ranges() (the synthesis reads them there);
// tests/unit/audio_corpus_test.cpp checks that no range overlaps any button type's click mode
// (datasets/buttons/*.json, frequency and decay each widened by 3 of its jitters): the corpus's
// transients are either sharper (ticks, key clicks: decay < 1 ms), longer (impacts, drops: > 12 ms)
// or lower (key bodies: < 1 kHz) than any button's click. The vowels' formant filters are not
// listed: they shape a pitched pulse train (90-260 Hz), a sustained sound, not a transient.
#include <cstdint>
#include <string>
#include <vector>

namespace ipress::ast {

constexpr int kCorpusRateHz = 16000;
constexpr int kCorpusClipSamples = 48000;

/// Names of the procedural classes, index = label.
const std::vector<std::string>& corpus_classes();

/// A family of damped sinusoids a * exp(-t / decay) * sin(2 pi f t) of one class: the frequency and
/// decay ranges every such mode of the class is drawn from (after all per-mode scalings).
struct ModalRange {
  std::string name;  // "<class>" or "<class>/<part>"
  double freq_lo_hz, freq_hi_hz, decay_lo_s, decay_hi_s;
};
const std::vector<ModalRange>& corpus_modal_ranges();

struct CorpusOptions {
  uint64_t seed = 0;
  double snr_db_min = 5.0, snr_db_max = 40.0;
  // Mixtures (corpus_mixture): the probability of a foreground, and again of a second; each
  // foreground's peak relative to the clip's own class, in dB.
  double mix_probability = 0.5;
  double foreground_db_min = -20.0, foreground_db_max = 0.0;
};

/// A clip with every class it contains (labels[0]: its own class, then its foregrounds).
struct MixedClip {
  std::vector<float> samples;
  std::vector<int> labels;
};

/// The samples of clip k (class k mod num classes).
std::vector<float> corpus_clip(int64_t k, const CorpusOptions& options = {});
/// A clip of a given class drawn with stream id k (for held-out sets use another seed).
std::vector<float> synthesize(int label, uint64_t seed, uint64_t stream, const CorpusOptions& options = {});

/// Clip k as a multi-label mixture, like an AudioSet clip: its class (k mod num classes), plus
/// foregrounds of other classes (CorpusOptions::mix_probability), then the background and gain as
/// for single clips. A foreground's ticks or typing are brief (0.05-0.6 s), so a class can be
/// present as one short event in a clip dominated by another sound.
MixedClip corpus_mixture(int64_t k, const CorpusOptions& options = {});
MixedClip synthesize_mixture(int label, uint64_t seed, uint64_t stream, const CorpusOptions& options = {});

/// Labelled clips read from a folder (see above).
struct FolderCorpus {
  std::vector<std::string> classes;
  std::vector<std::vector<float>> clips;  // 48000 samples each
  std::vector<int> labels;
};
FolderCorpus load_folder_corpus(const std::string& dir);

}  // namespace ipress::ast
