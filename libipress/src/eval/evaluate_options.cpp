// EvaluateOptions' rows (eval/rollouts.h evaluate_options) and `ipress evaluate`'s dispatch. The
// keys of the Setting rows are those of the pipeline's records since they began.
#include "ipress/eval/rollouts.h"
#include "ipress/runs/real_cell_runs.h"

namespace ipress::eval {

EvaluationSummary evaluate(const EvaluateOptions& options) {
  EvaluateOptions o = options;
  if (o.scripted_expert == !o.policy_path.empty()) throw Error("evaluate: give exactly one of --policy FILE and --expert");
  if (o.ddpm && o.inference_steps > 0)
    throw Error("evaluate: --inference-steps is DDIM's; --ddpm always runs all training steps (give one of them)");
  if (!o.cell_url.empty()) {
    // the real cell: its config checked now (before a policy is loaded), connected per worker
    const std::string url = o.cell_url, path = o.cell_config_path;
    const runs::RealCellStage stage =
        runs::prepare_real_cell(url, path, "evaluate", o.expert, o.cell.image_height, o.cell.image_width);
    o.expert = stage.expert;  // the taught start box
    o.threads = 1;            // one robot
    o.backend.button_type = stage.button_type;
    o.backend.env = [url, path](const EvaluateOptions& e) {
      return runs::prepare_real_cell(url, path, "evaluate", e.expert, e.cell.image_height, e.cell.image_width).env_json;
    };
    o.backend.make = [url, path](const EvaluateOptions& e, int) {
      return runs::prepare_real_cell(url, path, "evaluate", e.expert, e.cell.image_height, e.cell.image_width)
          .connect(e.cell.image_height, e.cell.image_width);
    };
  }
  return o.scripted_expert ? evaluate_expert(o) : evaluate_checkpoint(o, o.policy_path, o.ast_path);
}

const OptionTable<EvaluateOptions>& evaluate_options() {
  static const OptionTable<EvaluateOptions> table = [] {
    using T = EvaluateOptions;
    OptionTable<T> t("evaluate");
    t.add("policy", "--policy", &T::policy_path, "trained policy checkpoint (policy_S.safetensors)").run();
    t.add("ast", "--ast", &T::ast_path,
          "the policy's AST if it moved (default: the path its checkpoint records; the content hash must match)")
        .run();
    t.add_switch("expert", "--expert", &T::scripted_expert, true, "evaluate the scripted expert through the same loop instead")
        .run();
    t.add("name", "--name", &T::policy_name,
          "the policy's name in the file and the report (default: the checkpoint's file stem)")
        .run();
    t.add("condition", "--condition", &T::condition,
          "what this evaluation varies against the study's main one (e.g. \"audio latency 150 ms\"); "
          "wasserstein-report tabulates it apart from the main ranking")
        .run();
    t.add("rollouts", "--rollouts", &T::rollouts, "number of rollouts");
    t.add("video_first", "--video-first", &T::video_first, "store full frames only for the first K rollouts (-1 = all)");
    t.add("audio_latency_ms", "--audio-latency-ms", &T::audio_latency_ms,
          "audio pipeline latency applied to what the policy hears");
    t.add_nested("time_limit_s", "--time-limit", [](T& o) -> double& { return o.expert.rollout.time_limit_s; },
                 "seconds of simulated time per rollout before a timeout");
    t.add("inference_steps", "--inference-steps", &T::inference_steps, "DDIM denoising steps (0: the checkpoint's)")
        .when_set();
    t.add_switch("ddpm", "--ddpm", &T::ddpm, true,
                 "sample with DDPM over all 100 training steps instead of DDIM (slower)")
        .when_set();
    t.add("out", "--out", &T::out, "output rollouts file (HDF5, layout in datasets/SCHEMA.md)").run().required();
    t.add("seed", "--seed", &T::seed, "run seed (rollout i uses a seed derived from it and i)").run();
    t.add("threads", "--threads", &T::threads, "threads: up to this many rollouts at once, the threads split evenly between their kernels").run();
    t.add_nested("button_type", "--button", [](T& o) -> std::string& { return o.cell.button_type; },
                 "button type (datasets/buttons/<TYPE>.json)")
        .run();
    t.add_nested("image_height", "", [](T& o) -> int& { return o.cell.image_height; }, "wrist camera height").run();
    t.add_nested("image_width", "", [](T& o) -> int& { return o.cell.image_width; }, "wrist camera width").run();
    t.add_form(
        "--image-size", [](const T& o) { return sim::image_size_text(o.cell.image_height, o.cell.image_width); },
        [](T& o, const std::string& s) { sim::parse_image_size(s, o.cell.image_height, o.cell.image_width); }, "HxW",
        "wrist camera size HxW for --expert (as the expert dataset's; a policy brings its own)");
    t.add("cell", "--cell", &T::cell_url, "evaluate on the real cell at ur://HOST[:PORT] instead of the simulator").run();
    t.add("cell_config", "--cell-config", &T::cell_config_path, "the real cell's config (JSON from `ipress cell-teach`)")
        .run();
    t.add_switch("overwrite", "--overwrite", &T::overwrite, true, "replace an existing output").run();
    t.add_switch("resume", "--resume", &T::resume, true,
                 "continue an interrupted run from <out>.parts (same policy and settings)")
        .run();
    return t;
  }();
  return table;
}

}  // namespace ipress::eval
