// ipress pretrain-ast: the generic AST encoder (ast/ast_pretrain.h).
#include "commands.h"
#include "ipress/ast/ast_pretrain.h"

namespace ipress::apps {

void add_pretrain_ast_command(CLI::App& app) {
  auto o = std::make_shared<ast::PretrainOptions>();
  CLI::App* sub = app.add_subcommand("pretrain-ast", "train the generic audio encoder -> ast_generic.safetensors");
  sub->add_option("--preset", o->preset, "ast-tiny, ast-small or ast-base")->capture_default_str();
  sub->add_option("--out", o->out, "checkpoint (safetensors)")->required();
  sub->add_option("--report", o->report, "JSON report (default: <out stem>.json)");
  sub->add_option("--tstride", o->tstride, "patch time stride overriding the preset's (ast-tiny: 16 misses the last 100 ms)");
  sub->add_option("--fstride", o->fstride, "patch frequency stride overriding the preset's");
  sub->add_option("--steps", o->steps, "optimiser steps")->capture_default_str();
  sub->add_option("--batch", o->batch, "clips per step")->capture_default_str();
  sub->add_option("--lr", o->lr, "peak learning rate")->capture_default_str();
  sub->add_option("--freq-mask", o->freq_mask, "SpecAugment: widest frequency mask (mel bins; -1: none for the procedural corpus, 48 for a folder)")->capture_default_str();
  sub->add_option("--time-mask", o->time_mask, "SpecAugment: widest time mask (frames of 10 ms; -1: none for the procedural corpus, 56 for a folder)")->capture_default_str();
  sub->add_option("--mix", o->mix_probability,
                  "multi-label mixtures with binary cross-entropy (AudioSet-style): probability of a foreground sound (0: one class per clip)")
      ->capture_default_str();
  sub->add_option("--threads", o->threads, "threads (0: all cores)")->capture_default_str();
  sub->add_option("--seed", o->seed, "seed")->capture_default_str();
  sub->add_option("--valid-per-class", o->valid_per_class, "held-out clips per class (procedural corpus)")->capture_default_str();
  sub->add_option("--from-folder", o->from_folder, "train on DIR/<class>/*.wav instead of the procedural corpus");
  sub->add_option("--import-hf", o->import_hf, "convert a Hugging Face AST safetensors file instead of training");
  sub->callback([o]() { ast::pretrain_ast(*o); });
}

}  // namespace ipress::apps
