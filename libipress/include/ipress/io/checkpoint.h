#pragma once
// Checkpoints: a Module's state_dict in a safetensors file (io/safetensors.h) with metadata, and
// optionally Adam/AdamW state for resuming.
//
// File layout (schema version kCheckpointSchemaVersion):
//   tensors   "<state_dict key>"                  F32, the model (loadable by PyTorch as is)
//             "optimizer.exp_avg.<param name>"    F32, Adam first moment   } only with an
//             "optimizer.exp_avg_sq.<param name>" F32, Adam second moment  } optimiser, for
//             "optimizer.step.<param name>"       I64 (1), per-parameter step } parameters stepped
//   metadata  ipress.schema_version, ipress.version, ipress.model_type, ipress.model_config (JSON),
//             ipress.step, ipress.optimizer ("adam" | "adamw", if saved), plus caller keys.
// Loading checks the schema version, the model type and config (compared as parsed JSON) before
// touching the model, then loads strictly; every mismatch is an ipress::Error naming the file,
// what it holds and what was expected.
#include <cstdint>
#include <map>
#include <string>

#include "ipress/base/error.h"
#include "ipress/core/allocator.h"
#include "ipress/io/safetensors.h"
#include "ipress/nn/module.h"
#include "ipress/optim/adam.h"

namespace ipress::io {

constexpr int kCheckpointSchemaVersion = 1;

struct CheckpointMeta {
  std::string model_type;          // e.g. "resnet18", "ast-base", "unet1d"
  std::string model_config = "{}";  // JSON text of the model's configuration
  int64_t step = 0;                // training steps done
  /// Extra caller metadata (keys must not start with "ipress.").
  std::map<std::string, std::string> extra;
};

/// Writes model (and optimizer state if given; its parameters must be parameters of model) to
/// path atomically (<path>.tmp then rename).
void save_checkpoint(const std::string& path, const nn::Module& model, const CheckpointMeta& meta,
                     const optim::Adam* optimizer = nullptr);

/// Reads and validates the metadata only (throws if the file is not an ipress checkpoint).
CheckpointMeta read_checkpoint_meta(const std::string& path);

/// Loads into model (and optimizer, which then must be of the saved kind). Throws before
/// modifying anything if the schema, model type or config differ from the expected ones, or if
/// an optimizer is requested but the file has no optimiser state. Returns the file's metadata.
CheckpointMeta load_checkpoint(const std::string& path, nn::Module& model, const std::string& model_type,
                               const std::string& model_config, optim::Adam* optimizer = nullptr);

/// The memory a model built from the configuration of the checkpoint at `path` may take: every
/// parameter is stored in the file (loading is strict), so 4 x the file's size + 256 MiB leaves
/// room for construction temporaries while refusing a configuration that claims far more.
int64_t model_budget_bytes(const std::string& path);

/// Builds the model of a checkpoint: make() (which parses the configuration and constructs) under
/// AllocationBudget(model_budget_bytes(path)). Any ipress::Error from make() comes out naming path
/// (the configuration's own messages do not know the file); an exceeded budget says the
/// configuration asks for more than the file holds.
template <class Make>
auto build_checkpoint_model(const std::string& path, Make&& make) -> decltype(make()) {
  try {
    AllocationBudget budget(model_budget_bytes(path));
    return make();
  } catch (const AllocationBudgetExceeded& e) {
    throw Error(path + ": its model configuration needs more memory than its weights could fill (" + e.what() +
                "); a corrupt or edited ipress.model_config?");
  } catch (const Error& e) {
    if (std::string(e.what()).find(path) != std::string::npos) throw;
    throw Error(path + ": " + e.what());
  }
}

/// Tensors of a safetensors file as (name, float32 tensor) pairs in sorted name order; float
/// dtypes converted, integer dtypes (e.g. PyTorch's int64 num_batches_tracked) widened to float.
/// Names starting with `skip_prefix` (if non-empty) are left out.
nn::NamedTensors named_tensors(const SafetensorsFile& file, const std::string& skip_prefix = "");

/// Adds each tensor as F32 under prefix + name.
void add_named_tensors(SafetensorsFile& file, const nn::NamedTensors& tensors, const std::string& prefix = "");

}  // namespace ipress::io
