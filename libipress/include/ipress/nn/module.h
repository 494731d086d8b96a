#pragma once
// nn::Module: the base of every layer and model. A module owns named parameters (trainable
// leaves), named buffers (non-trainable state such as BatchNorm running statistics) and named
// child modules; their dotted names equal PyTorch's state_dict keys ("layer1.0.conv1.weight").
//
// - Registration order is kept and defines the order of named_parameters()/state_dict(): per
//   module its parameters, then its buffers, then each child recursively (PyTorch's order).
// - Tensors are shared handles: a layer keeps its `weight` member and the registry refers to the
//   same storage. load_state_dict() and optimisers update values IN PLACE, never rebind.
// - Modules are created with std::make_shared and are not copyable.
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "ipress/core/tensor.h"

namespace ipress::nn {

/// Ordered (name, tensor) pairs, as PyTorch's state_dict.
using NamedTensors = std::vector<std::pair<std::string, Tensor>>;

/// What load_state_dict(strict=false) skipped.
struct LoadResult {
  std::vector<std::string> missing_keys;     // in the module, absent from the state dict
  std::vector<std::string> unexpected_keys;  // in the state dict, absent from the module
};

class Module {
 public:
  Module() = default;
  virtual ~Module() = default;
  Module(const Module&) = delete;
  Module& operator=(const Module&) = delete;

  /// Short type name for messages ("Linear", "Conv2d", ...).
  virtual std::string type_name() const { return "Module"; }

  NamedTensors named_parameters() const;
  std::vector<Tensor> parameters() const;
  NamedTensors named_buffers() const;
  /// Parameters and buffers: what a checkpoint stores.
  NamedTensors state_dict() const;
  std::vector<std::pair<std::string, std::shared_ptr<Module>>> named_children() const;

  /// Copies values from `state` into this module's parameters and buffers (in place, no tape).
  /// Any key whose shape differs throws. strict: missing or unexpected keys throw too; the one
  /// message lists every missing, unexpected and mis-shaped key by name. Not strict: they are
  /// returned instead.
  LoadResult load_state_dict(const NamedTensors& state, bool strict = true);

  /// Training mode for this module and all children (BatchNorm, Dropout behave differently).
  void train(bool on = true);
  void eval() { train(false); }
  bool is_training() const { return training_; }

  /// Drops the gradients of all parameters.
  void zero_grad();
  /// Marks every parameter trainable or frozen (frozen ones get no gradient; EMA copies them).
  void requires_grad_(bool on);
  /// Total number of parameter elements.
  int64_t num_parameters() const;

 protected:
  /// Registers a trainable leaf (sets requires_grad). The name must be new and contain no '.'.
  Tensor register_parameter(const std::string& name, Tensor value);
  Tensor register_buffer(const std::string& name, Tensor value);
  template <class M>
  std::shared_ptr<M> register_module(const std::string& name, std::shared_ptr<M> module) {
    add_child(name, module);
    return module;
  }

 private:
  void add_child(const std::string& name, std::shared_ptr<Module> module);
  void check_new_name(const std::string& name) const;
  void collect(const std::string& prefix, bool params, bool buffers, NamedTensors& out) const;

  NamedTensors parameters_;
  NamedTensors buffers_;
  std::vector<std::pair<std::string, std::shared_ptr<Module>>> children_;
  bool training_ = true;
};

/// A module with one tensor in and one out (what Sequential chains).
class UnaryModule : public Module {
 public:
  virtual Tensor forward(const Tensor& x) = 0;
  Tensor operator()(const Tensor& x) { return forward(x); }
};

/// Children named "0", "1", ... without a forward of its own (torch.nn.ModuleList), for blocks
/// a model calls itself. at(i) is bounds checked and returns the child as its type.
class ModuleList : public Module {
 public:
  std::string type_name() const override { return "ModuleList"; }
  template <class M>
  std::shared_ptr<M> push_back(std::shared_ptr<M> module) {
    register_module(std::to_string(items_.size()), module);
    items_.push_back(module);
    return module;
  }
  size_t size() const { return items_.size(); }
  template <class M = Module>
  M& at(size_t i) const {
    check_index(i);
    return static_cast<M&>(*items_[i]);
  }

 private:
  void check_index(size_t i) const;
  std::vector<std::shared_ptr<Module>> items_;
};

}  // namespace ipress::nn
