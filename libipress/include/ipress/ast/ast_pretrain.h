#pragma once
// `ipress pretrain-ast`: a generic AST sound-event classifier (the AudioSet stand-in), or the
// conversion of a user's Hugging Face AST checkpoint.
// Training: clips from ast/corpus.h (procedural: clip k of the training stream, an endless
// balanced sequence; or --from-folder: every 5th file of each class held out, the rest shuffled
// per epoch) -> Kaldi fbank 298 x 128 -> SpecAugment (freq_mask, time_mask) ->
// normalise with the statistics of a training sample (stored in the checkpoint) -> AST ->
// cross entropy (or, mix_probability > 0, multi-label mixtures and binary cross-entropy); AdamW
// (weight decay 1e-2), cosine schedule with 10 % linear warm-up.
// Held-out: valid_per_class clips per class drawn with seed + 1 (procedural) or the held-out files;
// the report (JSON) gives accuracy overall and per class, and (mixtures) the mean average precision
// over held-out mixtures.
// import_hf: load_hf_ast (io/ast_import.h) into the preset's model with the checkpoint's own class
// count, AudioSet normalisation statistics; no training.
// Output: an AST checkpoint (ast/click_detector.h conventions, task "generic").
// Errors (ipress::Error): unknown preset, steps/batch <= 0, a bad folder or HF file.
#include <cstdint>
#include <string>
#include <vector>

#include "ipress/base/option_table.h"

namespace ipress::ast {

struct PretrainOptions {
  std::string preset = "ast-tiny";
  // Patch strides overriding the preset's (0: the preset's). ast-tiny's time stride 16 leaves the
  // last 10 frames (100 ms) of a 298-frame window outside every patch: exactly where the press
  // snap is at the press step. tstride 10 covers frames 0..295.
  int64_t fstride = 0, tstride = 0;
  std::string out;
  std::string report;          // default: out with ".json" instead of ".safetensors"
  int64_t steps = 300;
  int batch = 8;
  double lr = 3e-4;
  // SpecAugment mask widths (bins, frames); -1: none for the procedural corpus (an endless stream
  // that never repeats a clip leaves nothing to overfit, and masks only slow the learning: held-out
  // accuracy 0.49 against 0.33 after 700 steps, bench/RESULTS.md), AST's AudioSet share for a
  // folder (48 of 128 bins; 56 frames, as 192 of AudioSet's 1024). (96 frames, AST's ESC-50 value
  // for 512, would hide a third of a 298-frame window and often the only event of a clip.)
  int freq_mask = -1, time_mask = -1;
  // Procedural corpus only: > 0 trains on multi-label mixtures (ast/corpus.h corpus_mixture, this
  // probability of a foreground) with binary cross-entropy, as AST is trained on AudioSet; 0: one
  // class per clip, cross-entropy.
  double mix_probability = 0.5;
  std::string from_folder;
  std::string import_hf;
  int valid_per_class = 8;
  int threads = 0;
  uint64_t seed = 0;
  bool quiet = false;
};

struct PretrainReport {
  std::string preset, source;  // source: "procedural" | folder path | HF file
  std::vector<std::string> classes;
  int64_t steps = 0;
  std::vector<double> loss;                 // mean loss per 10 % of the steps
  double mix_probability = 0;
  double accuracy = 0;                      // held-out, single-class clips (argmax)
  double mixture_map = 0;                   // held-out mixtures: mean average precision (mixtures only)
  int64_t mixture_clips = 0;
  std::vector<double> class_accuracy;       // held-out, per class
  std::vector<int64_t> class_count;
  double seconds = 0;
  std::string json() const;
};

PretrainReport pretrain_ast(const PretrainOptions& options);

/// The rows of PretrainOptions (base/option_table.h): `ipress pretrain-ast`'s flags and the
/// pipeline's "pretrain_ast" settings.
const OptionTable<PretrainOptions>& pretrain_options();


}  // namespace ipress::ast
