// ipress finetune-ast: the binary click detector from button-state labels (ast/click_detector.h).
#include "commands.h"
#include "ipress/ast/click_detector.h"

namespace ipress::apps {

void add_finetune_ast_command(CLI::App& app) {
  auto o = std::make_shared<ast::FinetuneOptions>();
  CLI::App* sub = app.add_subcommand("finetune-ast", "fine-tune the AST click detector on button-state labels");
  sub->add_option("--data", o->data, "demonstrations (HDF5, datasets/SCHEMA.md)")->required();
  sub->add_option("--init", o->init, "generic AST checkpoint (pretrain-ast)")->required();
  sub->add_option("--out", o->out, "click detector checkpoint (safetensors)")->required();
  sub->add_option("--report", o->report, "JSON report (default: <out stem>.json)");
  sub->add_option("--features", o->features_out,
                  "also write the detector's feature cache for --data (what `ipress features` makes) from the final "
                  "evaluation");
  sub->add_option("--preset", o->preset,
                  "quick (lr 2e-4, 16 epochs of <= 150 steps, foreign-sound mix 0.3) or paper (lr 1e-5, 10 full "
                  "epochs, no mix)")
      ->capture_default_str();
  sub->add_option("--epochs", o->epochs, "epochs (0: the preset's)");
  sub->add_option("--lr", o->lr, "peak learning rate (0: the preset's)");
  sub->add_option("--batch", o->batch, "windows per step")->capture_default_str();
  sub->add_option("--threads", o->threads, "threads (0: all cores)")->capture_default_str();
  sub->add_option("--seed", o->seed, "seed (shuffling, SpecAugment, head init)")->capture_default_str();
  sub->add_option("--max-steps-per-epoch", o->max_steps_per_epoch, "cap optimiser steps per epoch (0: all windows; default: the preset's)");
  sub->add_option("--negatives-per-positive", o->negatives_per_positive,
                  "balanced sampling: other negatives per positive each epoch (0: all windows)")->capture_default_str();
  sub->add_option("--press-emphasis", o->press_emphasis,
                  "draw the windows around each press (contact before it, the first steps of the press) this many "
                  "times per epoch (1: off, the default)")
      ->default_str("1");
  sub->add_option("--onset-steps", o->onset_steps, "press emphasis and the report's error profile: positive windows from the press onset on")
      ->capture_default_str();
  sub->add_option("--contact-steps", o->contact_steps, "press emphasis and the report's error profile: negative windows before the press onset")
      ->capture_default_str();
  sub->add_option("--freq-mask", o->freq_mask, "SpecAugment frequency mask width (0: off)")->capture_default_str();
  sub->add_option("--time-mask", o->time_mask, "SpecAugment time mask width (0: off)")->capture_default_str();
  sub->add_flag("--resume", o->resume, "continue from --out after its last finished epoch");
  sub->add_flag("--no-probe", [o](int64_t) { o->probe = false; o->head_from_probe = false; },
                "skip the linear probe on the generic encoder (the head then starts random)");
  sub->add_option("--distractor-mix", o->distractor_mix,
                  "probability of mixing a segment of a foreign-sound track into a training window (0: off; "
                  "default: the preset's)");
  sub->add_option("--motor-mix", o->motor_mix,
                  "probability of mixing a segment of a track of the robot's own motion sound into a training window, so "
                  "that the detector cannot key on the motion (0: off, the default)");
  sub->add_flag("--random-head", [o](int64_t) { o->head_from_probe = false; },
                "start the click head at random instead of from the linear probe (LP-FT)");
  sub->callback([o]() { ast::finetune_ast(*o); });
}

}  // namespace ipress::apps
