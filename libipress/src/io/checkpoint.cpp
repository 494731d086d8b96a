#include "ipress/io/checkpoint.h"

#include <filesystem>

#include <nlohmann/json.hpp>

#include "ipress/base/error.h"
#include "ipress/base/version.h"
#include "ipress/kernels/conv.h"
#include "ipress/kernels/gemm.h"

namespace ipress::io {
namespace {

const char* kOpt = "optimizer.";

std::string param_name_of(const nn::NamedTensors& params, const Tensor& t, size_t index) {
  for (const auto& kv : params)
    if (kv.second.is_same(t)) return kv.first;
  throw Error("save_checkpoint: optimizer parameter " + std::to_string(index) + " of shape " + shape_str(t) +
              " is not a parameter of the model");
}

nlohmann::json parse_config(const std::string& text, const std::string& what) {
  try {
    return nlohmann::json::parse(text);
  } catch (const nlohmann::json::exception& e) {
    throw Error(what + ": model config is not valid JSON (" + e.what() + "): " + text);
  }
}

const std::string& meta_value(const SafetensorsFile& f, const std::string& key) {
  auto it = f.metadata.find(key);
  if (it == f.metadata.end())
    throw Error(f.source + ": not an ipress checkpoint (metadata '" + key + "' is missing)");
  return it->second;
}

CheckpointMeta meta_of(const SafetensorsFile& f) {
  const std::string& schema = meta_value(f, "ipress.schema_version");
  int version = 0;
  try {
    version = std::stoi(schema);
  } catch (const std::exception&) {
    throw Error(f.source + ": invalid ipress.schema_version '" + schema + "'");
  }
  if (version != kCheckpointSchemaVersion)
    throw Error(f.source + ": checkpoint schema version " + schema + " (written by ipress " +
                (f.metadata.count("ipress.version") ? f.metadata.at("ipress.version") : "?") +
                "), this ipress " + version_string() + " reads version " +
                std::to_string(kCheckpointSchemaVersion) + "; use the matching ipress version or retrain");
  CheckpointMeta m;
  m.model_type = meta_value(f, "ipress.model_type");
  m.model_config = meta_value(f, "ipress.model_config");
  try {
    m.step = std::stoll(meta_value(f, "ipress.step"));
  } catch (const std::invalid_argument&) {
    throw Error(f.source + ": invalid ipress.step");
  }
  for (const auto& kv : f.metadata)
    if (kv.first.rfind("ipress.", 0) != 0) m.extra[kv.first] = kv.second;
  return m;
}

}  // namespace

nn::NamedTensors named_tensors(const SafetensorsFile& file, const std::string& skip_prefix) {
  nn::NamedTensors out;
  for (const std::string& name : file.names()) {
    if (!skip_prefix.empty() && name.rfind(skip_prefix, 0) == 0) continue;
    const SafetensorsEntry& e = file.at(name);
    std::vector<float> values;
    switch (e.dtype) {
      case DType::F32: case DType::F16: case DType::BF16: case DType::F64:
        values = file.get_f32(name).values;
        break;
      default:
        for (int64_t v : file.get_i64(name)) values.push_back(float(v));
    }
    out.emplace_back(name, from_vector(values, Shape(e.shape)));
  }
  return out;
}

void add_named_tensors(SafetensorsFile& file, const nn::NamedTensors& tensors, const std::string& prefix) {
  for (const auto& kv : tensors) file.add_f32(prefix + kv.first, kv.second.shape().vec(), kv.second.data());
}

int64_t model_budget_bytes(const std::string& path) {
  std::error_code ec;
  const auto size = std::filesystem::file_size(path, ec);
  return 4 * static_cast<int64_t>(ec ? 0 : size) + (int64_t{256} << 20);
}

void save_checkpoint(const std::string& path, const nn::Module& model, const CheckpointMeta& meta,
                     const optim::Adam* optimizer) {
  parse_config(meta.model_config, path);
  SafetensorsFile f;
  f.source = path;
  const nn::NamedTensors state = model.state_dict();
  for (const auto& kv : state)
    if (kv.first.rfind(kOpt, 0) == 0)
      throw Error("save_checkpoint: model key '" + kv.first + "' collides with the optimizer prefix");
  add_named_tensors(f, state);
  for (const auto& kv : meta.extra) {
    if (kv.first.rfind("ipress.", 0) == 0)
      throw Error("save_checkpoint: extra metadata key '" + kv.first + "' uses the reserved prefix ipress.");
    f.metadata[kv.first] = kv.second;
  }
  f.metadata["ipress.schema_version"] = std::to_string(kCheckpointSchemaVersion);
  f.metadata["ipress.version"] = version_string();
  // The precision the weights were trained (or exported) at: kernels::MatmulPrecision.
  f.metadata["ipress.matmul_precision"] = kernels::to_string(kernels::matmul_precision());
  // and its convolutions' algorithm: kernels::ConvAlgorithm
  f.metadata["ipress.conv_algorithm"] = kernels::to_string(kernels::conv_algorithm());
  f.metadata["ipress.model_type"] = meta.model_type;
  f.metadata["ipress.model_config"] = meta.model_config;
  f.metadata["ipress.step"] = std::to_string(meta.step);
  if (optimizer) {
    f.metadata["ipress.optimizer"] = optimizer->options().decoupled_weight_decay ? "adamw" : "adam";
    const nn::NamedTensors params = model.named_parameters();
    for (size_t i = 0; i < optimizer->params().size(); ++i) {
      const std::string name = param_name_of(params, optimizer->params()[i], i);
      if (!optimizer->exp_avg()[i].defined()) continue;  // never stepped
      f.add_f32(std::string(kOpt) + "exp_avg." + name, optimizer->exp_avg()[i].shape().vec(),
                optimizer->exp_avg()[i].data());
      f.add_f32(std::string(kOpt) + "exp_avg_sq." + name, optimizer->exp_avg_sq()[i].shape().vec(),
                optimizer->exp_avg_sq()[i].data());
      f.add_i64(std::string(kOpt) + "step." + name, {1}, {optimizer->steps()[i]});
    }
  }
  write_safetensors(path, f);
}

CheckpointMeta read_checkpoint_meta(const std::string& path) { return meta_of(read_safetensors(path)); }

CheckpointMeta load_checkpoint(const std::string& path, nn::Module& model, const std::string& model_type,
                               const std::string& model_config, optim::Adam* optimizer) {
  const SafetensorsFile f = read_safetensors(path);
  const CheckpointMeta meta = meta_of(f);
  if (meta.model_type != model_type || parse_config(meta.model_config, path) != parse_config(model_config, path + ": the expected"))
    throw Error(path + ": checkpoint holds model '" + meta.model_type + "' with config " + meta.model_config +
                ", but the model to load is '" + model_type + "' with config " + model_config +
                "; pass the settings the checkpoint was trained with (or train a new one)");
  const nn::NamedTensors params = model.named_parameters();
  std::vector<std::string> opt_names;
  if (optimizer) {
    if (!f.metadata.count("ipress.optimizer"))
      throw Error(path + ": checkpoint has no optimizer state to resume from (it was saved without one)");
    const std::string kind = optimizer->options().decoupled_weight_decay ? "adamw" : "adam";
    if (f.metadata.at("ipress.optimizer") != kind)
      throw Error(path + ": checkpoint has " + f.metadata.at("ipress.optimizer") + " state, resuming with " + kind);
    // Training resumed at another precision would mix two numerics in one run (checkpoints from
    // before the precision was recorded were trained at highest).
    const auto it = f.metadata.find("ipress.matmul_precision");
    const std::string trained = it == f.metadata.end() ? "highest" : it->second;
    const std::string now = kernels::to_string(kernels::matmul_precision());
    if (trained != now)
      throw Error(path + ": training was started at --matmul-precision " + trained + ", resuming at " + now +
                  "; resume with --matmul-precision " + trained + " (or start a new run)");
    // Likewise the convolution algorithm (checkpoints from before it was recorded: not checked).
    // ("winograd", which session 28's builds wrote, is winograd-2x2; an unknown name never matches.)
    const auto ca = f.metadata.find("ipress.conv_algorithm");
    const kernels::ConvAlgorithm conv_now = kernels::conv_algorithm();
    const auto same_algorithm = [&](const std::string& name) {
      try {
        return kernels::parse_conv_algorithm(name) == conv_now;
      } catch (const Error&) {
        return false;
      }
    };
    if (ca != f.metadata.end() && !same_algorithm(ca->second))
      throw Error(path + ": training was started at --conv-algorithm " + ca->second + ", resuming at " +
                  kernels::to_string(conv_now) + "; resume with --conv-algorithm " + ca->second + " (or start a new run)");
    for (size_t i = 0; i < optimizer->params().size(); ++i)
      opt_names.push_back(param_name_of(params, optimizer->params()[i], i));
  }
  // Optimiser state is read and checked before the model is touched.
  std::vector<Tensor> exp_avg(opt_names.size()), exp_avg_sq(opt_names.size());
  std::vector<int64_t> steps(opt_names.size(), 0);
  for (size_t i = 0; i < opt_names.size(); ++i) {
    const std::string m = std::string(kOpt) + "exp_avg." + opt_names[i];
    const std::string v = std::string(kOpt) + "exp_avg_sq." + opt_names[i];
    const std::string s = std::string(kOpt) + "step." + opt_names[i];
    if (!f.contains(m)) continue;  // parameter never stepped
    const Shape shape = optimizer->params()[i].shape();
    const FloatArray ma = f.get_f32(m), va = f.get_f32(v);
    if (Shape(ma.shape) != shape || Shape(va.shape) != shape)
      throw Error(path + ": optimizer state of '" + opt_names[i] + "' has shape " + Shape(ma.shape).str() +
                  ", parameter has " + shape.str());
    const std::vector<int64_t> step = f.get_i64(s);
    if (step.size() != 1 || step[0] < 1) throw Error(path + ": bad optimizer step entry for '" + opt_names[i] + "'");
    exp_avg[i] = from_vector(ma.values, shape);
    exp_avg_sq[i] = from_vector(va.values, shape);
    steps[i] = step[0];
  }
  try {
    model.load_state_dict(named_tensors(f, kOpt), true);
  } catch (const Error& e) {
    throw Error(path + ": " + e.what());
  }
  if (optimizer) {
    optimizer->exp_avg() = exp_avg;
    optimizer->exp_avg_sq() = exp_avg_sq;
    optimizer->steps() = steps;
  }
  return meta;
}

}  // namespace ipress::io
