// ipress evaluate: closed-loop rollouts of a policy (or the scripted expert) -> eval.h5 (eval/rollouts.h).
#include <regex>
#include <thread>

#include "commands.h"
#include "ipress/base/error.h"
#include "ipress/eval/rollouts.h"

namespace ipress::apps {

void add_evaluate_command(CLI::App& app) {
  auto opt = std::make_shared<eval::EvaluateOptions>();
  auto image_size = std::make_shared<std::string>("240x320");
  auto policy = std::make_shared<std::string>();
  auto expert = std::make_shared<bool>(false);
  auto ast = std::make_shared<std::string>();
  auto latency_ms = std::make_shared<double>(50.0);
  opt->threads = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  CLI::App* sub = app.add_subcommand("evaluate", "closed-loop rollouts of a policy -> eval.h5");
  sub->add_option("--policy", *policy, "trained policy checkpoint (policy_S.safetensors)");
  sub->add_option("--ast", *ast,
                  "the policy's AST if it moved (default: the path its checkpoint records; the content hash must match)");
  sub->add_option("--audio-latency-ms", *latency_ms, "audio pipeline latency applied to what the policy hears")
      ->capture_default_str();
  sub->add_flag("--expert", *expert, "evaluate the scripted expert through the same loop instead");
  sub->add_option("--name", opt->policy_name, "the policy's name in the file and the report (default: the checkpoint's file stem)");
  sub->add_option("--condition", opt->condition,
                  "what this evaluation varies against the study's main one (e.g. \"audio latency 150 ms\"); "
                  "wasserstein-report tabulates it apart from the main ranking");
  sub->add_option("--rollouts", opt->rollouts, "number of rollouts")->capture_default_str();
  sub->add_option("--out", opt->out, "output rollouts file (HDF5, layout in datasets/SCHEMA.md)")->required();
  sub->add_option("--seed", opt->seed, "run seed (rollout i uses a seed derived from it and i)")->capture_default_str();
  sub->add_option("--threads", opt->threads, "rollouts simulated in parallel")->capture_default_str();
  sub->add_option("--video-first", opt->video_first, "store full frames only for the first K rollouts (-1 = all)")
      ->capture_default_str();
  sub->add_option("--button", opt->cell.button_type, "button type (datasets/buttons/<TYPE>.json)")->capture_default_str();
  sub->add_option("--image-size", *image_size, "wrist camera size HxW for --expert (as the expert dataset's; a policy brings its own)")->capture_default_str();
  sub->add_option("--time-limit", opt->expert.rollout.time_limit_s,
                  "seconds of simulated time per rollout before a timeout (smoke tests; the default is the collection's)")
      ->capture_default_str();
  sub->add_flag("--overwrite", opt->overwrite, "replace an existing output");
  sub->add_flag("--resume", opt->resume, "continue an interrupted run from <out>.parts (same policy and settings)");
  sub->add_option("--inference-steps", opt->inference_steps, "DDIM denoising steps (0: the checkpoint's)")
      ->capture_default_str();
  sub->add_flag("--ddpm", opt->ddpm, "sample with DDPM over all 100 training steps instead of DDIM (slower)");
  sub->callback([opt, image_size, policy, expert, ast, latency_ms]() {
    std::smatch m;
    if (!std::regex_match(*image_size, m, std::regex(R"((\d+)x(\d+))")))
      throw Error("evaluate: --image-size must look like 240x320 (height x width), got '" + *image_size + "'");
    opt->cell.image_height = std::stoi(m[1]);
    opt->cell.image_width = std::stoi(m[2]);
    if (*expert == !policy->empty()) throw Error("evaluate: give exactly one of --policy FILE and --expert");
    if (opt->ddpm && opt->inference_steps > 0)
      throw Error("evaluate: --inference-steps is DDIM's; --ddpm always runs all training steps (give one of them)");
    if (*expert) {
      eval::evaluate_expert(*opt);
      return;
    }
    opt->audio_latency_s = *latency_ms / 1000.0;
    eval::evaluate_checkpoint(*opt, *policy, *ast);
  });
}

}  // namespace ipress::apps
