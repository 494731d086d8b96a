#include "ipress/nn/module.h"

#include <map>
#include <set>

#include "ipress/base/error.h"
#include "ipress/core/autograd.h"

namespace ipress::nn {

void Module::check_new_name(const std::string& name) const {
  if (name.empty() || name.find('.') != std::string::npos)
    throw Error(type_name() + ": invalid parameter/buffer/module name '" + name + "'");
  for (const auto& p : parameters_)
    if (p.first == name) throw Error(type_name() + ": name '" + name + "' is already registered");
  for (const auto& b : buffers_)
    if (b.first == name) throw Error(type_name() + ": name '" + name + "' is already registered");
  for (const auto& c : children_)
    if (c.first == name) throw Error(type_name() + ": name '" + name + "' is already registered");
}

Tensor Module::register_parameter(const std::string& name, Tensor value) {
  check_new_name(name);
  if (!value.defined()) throw Error(type_name() + ": parameter '" + name + "' is undefined");
  if (!value.is_leaf()) value = value.detach();
  value.set_requires_grad(true);
  parameters_.emplace_back(name, value);
  return value;
}

Tensor Module::register_buffer(const std::string& name, Tensor value) {
  check_new_name(name);
  if (!value.defined()) throw Error(type_name() + ": buffer '" + name + "' is undefined");
  buffers_.emplace_back(name, value);
  return value;
}

void Module::add_child(const std::string& name, std::shared_ptr<Module> module) {
  check_new_name(name);
  if (!module) throw Error(type_name() + ": child module '" + name + "' is null");
  module->train(training_);
  children_.emplace_back(name, std::move(module));
}

void Module::collect(const std::string& prefix, bool params, bool buffers, NamedTensors& out) const {
  if (params)
    for (const auto& p : parameters_) out.emplace_back(prefix + p.first, p.second);
  if (buffers)
    for (const auto& b : buffers_) out.emplace_back(prefix + b.first, b.second);
  for (const auto& c : children_) c.second->collect(prefix + c.first + ".", params, buffers, out);
}

NamedTensors Module::named_parameters() const {
  NamedTensors out;
  collect("", true, false, out);
  return out;
}

std::vector<Tensor> Module::parameters() const {
  std::vector<Tensor> out;
  for (auto& p : named_parameters()) out.push_back(p.second);
  return out;
}

NamedTensors Module::named_buffers() const {
  NamedTensors out;
  collect("", false, true, out);
  return out;
}

NamedTensors Module::state_dict() const {
  NamedTensors out;
  collect("", true, true, out);
  return out;
}

std::vector<std::pair<std::string, std::shared_ptr<Module>>> Module::named_children() const {
  return children_;
}

LoadResult Module::load_state_dict(const NamedTensors& state, bool strict) {
  const NamedTensors mine = state_dict();
  std::map<std::string, const Tensor*> given;
  for (const auto& kv : state) given[kv.first] = &kv.second;
  std::set<std::string> known;
  LoadResult result;
  std::vector<std::string> mis_shaped;
  for (const auto& kv : mine) {
    known.insert(kv.first);
    auto it = given.find(kv.first);
    if (it == given.end()) {
      result.missing_keys.push_back(kv.first);
    } else if (!it->second->defined() || it->second->shape() != kv.second.shape()) {
      mis_shaped.push_back(kv.first + " (expected " + kv.second.shape().str() + ", got " +
                           shape_str(*it->second) + ")");
    }
  }
  for (const auto& kv : state)
    if (!known.count(kv.first)) result.unexpected_keys.push_back(kv.first);

  if (!mis_shaped.empty() || (strict && (!result.missing_keys.empty() || !result.unexpected_keys.empty()))) {
    std::string msg = "load_state_dict: state dict does not match " + type_name() + ":";
    auto list = [&](const char* what, const std::vector<std::string>& keys) {
      if (keys.empty()) return;
      msg += std::string(" ") + what + " " + std::to_string(keys.size()) + " [";
      for (size_t i = 0; i < keys.size(); ++i) msg += (i ? ", " : "") + keys[i];
      msg += "];";
    };
    list("missing", strict ? result.missing_keys : std::vector<std::string>{});
    list("unexpected", strict ? result.unexpected_keys : std::vector<std::string>{});
    list("mis-shaped", mis_shaped);
    msg.pop_back();
    throw Error(msg);
  }
  NoGradGuard no_grad;
  for (const auto& kv : mine) {
    auto it = given.find(kv.first);
    if (it != given.end()) {
      Tensor dst = kv.second;
      dst.copy_(*it->second);
    }
  }
  return result;
}

void Module::train(bool on) {
  training_ = on;
  for (auto& c : children_) c.second->train(on);
}

void Module::zero_grad() {
  for (auto& p : named_parameters()) p.second.zero_grad();
}

void Module::requires_grad_(bool on) {
  for (auto& p : named_parameters()) p.second.set_requires_grad(on);
}

void ModuleList::check_index(size_t i) const {
  if (i >= items_.size())
    throw Error("ModuleList: index " + std::to_string(i) + " out of range (size " + std::to_string(items_.size()) + ")");
}

int64_t Module::num_parameters() const {
  int64_t n = 0;
  for (const auto& p : named_parameters()) n += p.second.numel();
  return n;
}

}  // namespace ipress::nn
