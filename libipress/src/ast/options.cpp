// The rows of the AST stages' options: pretrain-ast, finetune-ast, features (base/option_table.h).
// The keys of the Setting rows are those of the pipeline's records since they began ("mix" for
// mix_probability); rows added later are recorded only when set, so older records stay valid.
#include "ipress/ast/ast_pretrain.h"
#include "ipress/ast/click_detector.h"
#include "ipress/ast/features.h"

namespace ipress::ast {

const OptionTable<PretrainOptions>& pretrain_options() {
  static const OptionTable<PretrainOptions> table = [] {
    using T = PretrainOptions;
    OptionTable<T> t("pretrain-ast");
    t.add("preset", "--preset", &T::preset, "ast-tiny, ast-small or ast-base");
    t.add("out", "--out", &T::out, "checkpoint (safetensors)").run().required();
    t.add("report", "--report", &T::report, "JSON report (default: <out stem>.json)").run();
    t.add("tstride", "--tstride", &T::tstride,
          "patch time stride overriding the preset's (0: the preset's; ast-tiny's 16 misses the last 100 ms)");
    t.add("fstride", "--fstride", &T::fstride, "patch frequency stride overriding the preset's (0: the preset's)");
    t.add("steps", "--steps", &T::steps, "optimiser steps");
    t.add("batch", "--batch", &T::batch, "clips per step");
    t.add("lr", "--lr", &T::lr, "peak learning rate").when_set();
    t.add("freq_mask", "--freq-mask", &T::freq_mask,
          "SpecAugment: widest frequency mask (mel bins; -1: none for the procedural corpus, 48 for a folder)");
    t.add("time_mask", "--time-mask", &T::time_mask,
          "SpecAugment: widest time mask (frames of 10 ms; -1: none for the procedural corpus, 56 for a folder)");
    t.add("mix", "--mix", &T::mix_probability,
          "multi-label mixtures with binary cross-entropy (AudioSet-style): probability of a foreground sound (0: one "
          "class per clip)");
    t.add("from_folder", "--from-folder", &T::from_folder, "train on DIR/<class>/*.wav instead of the procedural corpus")
        .when_set();
    t.add("import_hf", "--import-hf", &T::import_hf, "convert a Hugging Face AST safetensors file instead of training")
        .run();
    t.add("valid_per_class", "--valid-per-class", &T::valid_per_class, "held-out clips per class (procedural corpus)");
    t.add("threads", "--threads", &T::threads, "threads (0: all cores)").run();
    t.add("seed", "--seed", &T::seed, "seed").run();
    t.add_switch("quiet", "--quiet", &T::quiet, true, "no progress lines").view();
    return t;
  }();
  return table;
}

const OptionTable<FinetuneOptions>& finetune_options() {
  static const OptionTable<FinetuneOptions> table = [] {
    using T = FinetuneOptions;
    OptionTable<T> t("finetune-ast");
    t.add("data", "--data", &T::data, "demonstrations (HDF5, datasets/SCHEMA.md)").run().required();
    t.add("init", "--init", &T::init, "generic AST checkpoint (pretrain-ast)").run().required();
    t.add("out", "--out", &T::out, "click detector checkpoint (safetensors)").run().required();
    t.add("report", "--report", &T::report, "JSON report (default: <out stem>.json)").run();
    t.add("features", "--features", &T::features_out,
          "also write the detector's feature cache for --data (what `ipress features` makes) from the final evaluation")
        .run();
    t.add("preset", "--preset", &T::preset,
          "quick (lr 2e-4, 16 epochs of <= 150 steps, foreign-sound mix 0.3) or paper (lr 1e-5, 10 full epochs, no mix)");
    t.add("epochs", "--epochs", &T::epochs, "epochs (0: the preset's)");
    t.add("lr", "--lr", &T::lr, "peak learning rate (0: the preset's)").when_set();
    t.add("batch", "--batch", &T::batch, "windows per step");
    t.add("threads", "--threads", &T::threads, "threads (0: all cores)").run();
    t.add("seed", "--seed", &T::seed, "seed (shuffling, SpecAugment, head init)").run();
    t.add("max_steps_per_epoch", "--max-steps-per-epoch", &T::max_steps_per_epoch,
          "cap optimiser steps per epoch (0: all windows; unset: the preset's)");
    t.add("stop_after_epochs", "--stop-after-epochs", &T::stop_after_epochs,
          "return after this many epochs in this call (0: all; --resume continues)")
        .run();
    t.add("valid_every", "--valid-every", &T::valid_every,
          "run the validation pass after every N-th epoch and after the last (1: every epoch); only the report's "
          "per-epoch curve changes")
        .when_set();
    t.add("negatives_per_positive", "--negatives-per-positive", &T::negatives_per_positive,
          "balanced sampling: other negatives per positive each epoch (0: all windows)");
    t.add("hard_radius", "--hard-radius", &T::hard_radius,
          "balanced sampling: negatives within this many steps of a press are always trained")
        .when_set();
    t.add("press_emphasis", "--press-emphasis", &T::press_emphasis,
          "draw the windows around each press (contact before it, the first steps of the press) this many times per "
          "epoch (1: off; 0: the preset's, 1)");
    t.add("onset_steps", "--onset-steps", &T::onset_steps,
          "press emphasis and the report's error profile: positive windows from the press onset on")
        .when_set();
    t.add("contact_steps", "--contact-steps", &T::contact_steps,
          "press emphasis and the report's error profile: negative windows before the press onset")
        .when_set();
    t.add("weight_decay", "--weight-decay", &T::weight_decay, "AdamW weight decay").when_set();
    t.add("freq_mask", "--freq-mask", &T::freq_mask, "SpecAugment frequency mask width (0: off)").when_set();
    t.add("time_mask", "--time-mask", &T::time_mask, "SpecAugment time mask width (0: off)").when_set();
    t.add("threshold", "--threshold", &T::threshold, "p(pressed) at or above which the state is pressed").when_set();
    t.add_switch("probe", "--no-probe", &T::probe, false,
                 "skip the linear probe on the generic encoder (the head then starts random)");
    t.add_switch("head_from_probe", "--random-head", &T::head_from_probe, false,
                 "start the click head at random instead of from the linear probe (LP-FT)")
        .when_set();
    t.add("distractor_mix", "--distractor-mix", &T::distractor_mix,
          "probability of mixing a segment of a foreign-sound track into a training window (0: off; unset: the "
          "preset's)");
    t.add("distractor_rate_hz", "--distractor-rate-hz", &T::distractor_rate_hz,
          "events per second in the foreign-sound track")
        .when_set();
    t.add("motor_mix", "--motor-mix", &T::motor_mix,
          "probability of mixing a segment of a track of the robot's own motion sound into a training window, so that "
          "the detector cannot key on the motion (0: off, the default)");
    t.add("motor_max_speed_mps", "--motor-max-speed", &T::motor_max_speed_mps,
          "the motion-sound track's fastest speed (m/s)")
        .when_set();
    t.add_switch("resume", "--resume", &T::resume, true, "continue from --out after its last finished epoch").run();
    t.add_switch("quiet", "--quiet", &T::quiet, true, "no printed table").view();
    return t;
  }();
  return table;
}

const OptionTable<FeatureCacheOptions>& feature_cache_options() {
  static const OptionTable<FeatureCacheOptions> table = [] {
    using T = FeatureCacheOptions;
    OptionTable<T> t("features");
    t.add("data", "--data", &T::data, "episode file (HDF5)").run().required();
    t.add("ast", "--ast", &T::ast, "AST checkpoint").run().required();
    t.add("out", "--out", &T::out, "feature cache (HDF5)").run().required();
    t.add("batch", "--batch", &T::batch, "windows per forward pass (the cache does not depend on it)").run();
    t.add("threads", "--threads", &T::threads, "threads (0: all cores)").run();
    t.add_switch("force", "--force", &T::force, true, "rebuild even if the cache is up to date").run();
    t.add_switch("quiet", "--quiet", &T::quiet, true, "no progress lines").view();
    return t;
  }();
  return table;
}

}  // namespace ipress::ast
