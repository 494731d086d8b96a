// CollectOptions' rows (runs/collect.h collect_options). The keys of the Setting rows are those of
// the pipeline's records since they began.
#include "ipress/runs/collect.h"
#include "ipress/sim/cell_config.h"

namespace ipress::runs {

const OptionTable<CollectOptions>& collect_options() {
  static const OptionTable<CollectOptions> table = [] {
    using T = CollectOptions;
    OptionTable<T> t("collect");
    t.add("episodes", "--episodes", &T::episodes, "number of demonstrations").required();
    t.add("out", "--out", &T::out, "output dataset (HDF5, layout in datasets/SCHEMA.md)").run().required();
    t.add("seed", "--seed", &T::seed, "run seed (episode i uses a seed derived from it and i)").run();
    t.add("button_type", "--button", &T::button_type, "button type (datasets/buttons/<TYPE>.json)");
    t.add("image_height", "", &T::image_height, "wrist camera height (pixels)");
    t.add("image_width", "", &T::image_width, "wrist camera width (pixels)");
    t.add_form(
        "--image-size", [](const T& o) { return sim::image_size_text(o.image_height, o.image_width); },
        [](T& o, const std::string& s) { sim::parse_image_size(s, o.image_height, o.image_width); }, "HxW",
        "wrist camera size HxW");
    t.add("threads", "--threads", &T::threads, "episodes simulated in parallel").run();
    t.add("valid_fraction", "--valid-fraction", &T::valid_fraction, "share of episodes in /mask/valid");
    t.add("cell", "--cell", &T::cell, "collect on the real cell at ur://HOST[:PORT] instead of the simulator").run();
    t.add("cell_config", "--cell-config", &T::cell_config, "the real cell's config (JSON from `ipress cell-teach`)").run();
    t.add_switch("resume", "--resume", &T::resume, true, "continue an interrupted run from <out>.parts").run();
    t.add_switch("overwrite", "--overwrite", &T::overwrite, true, "replace an existing output (and stale parts)").run();
    return t;
  }();
  return table;
}

}  // namespace ipress::runs
