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
#include <cstdint>
#include <string>
#include <vector>

namespace ipress::audio {

constexpr int kCorpusRateHz = 16000;
constexpr int kCorpusClipSamples = 48000;

/// Names of the procedural classes, index = label.
const std::vector<std::string>& corpus_classes();

struct CorpusOptions {
  uint64_t seed = 0;
  double snr_db_min = 5.0, snr_db_max = 40.0;
};

/// The samples of clip k (class k mod num classes).
std::vector<float> corpus_clip(int64_t k, const CorpusOptions& options = {});
/// A clip of a given class drawn with stream id k (for held-out sets use another seed).
std::vector<float> synthesize(int label, uint64_t seed, uint64_t stream, const CorpusOptions& options = {});

/// Labelled clips read from a folder (see above).
struct FolderCorpus {
  std::vector<std::string> classes;
  std::vector<std::vector<float>> clips;  // 48000 samples each
  std::vector<int> labels;
};
FolderCorpus load_folder_corpus(const std::string& dir);

}  // namespace ipress::audio
