#pragma once
// nn::Sequential: applies its children in order; they are named "0", "1", ... as in PyTorch
// (parameter-free children such as ReLU keep their index, so "2.weight" follows "0.weight").
#include <initializer_list>
#include <memory>
#include <vector>

#include "ipress/nn/module.h"

namespace ipress::nn {

class Sequential : public UnaryModule {
 public:
  Sequential() = default;
  Sequential(std::initializer_list<std::shared_ptr<UnaryModule>> modules);
  std::string type_name() const override { return "Sequential"; }

  /// Appends a child named by its index; returns it.
  template <class M>
  std::shared_ptr<M> push_back(std::shared_ptr<M> module) {
    append(module);
    return module;
  }
  Tensor forward(const Tensor& x) override;
  size_t size() const { return layers_.size(); }
  /// Child i (bounds checked).
  UnaryModule& operator[](size_t i) const;

 private:
  void append(std::shared_ptr<UnaryModule> module);
  std::vector<std::shared_ptr<UnaryModule>> layers_;
};

}  // namespace ipress::nn
