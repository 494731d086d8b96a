#include "ipress/nn/sequential.h"

#include "ipress/base/error.h"

namespace ipress::nn {

Sequential::Sequential(std::initializer_list<std::shared_ptr<UnaryModule>> modules) {
  for (const auto& m : modules) append(m);
}

void Sequential::append(std::shared_ptr<UnaryModule> module) {
  if (!module) throw Error("Sequential: cannot append a null module");
  register_module(std::to_string(layers_.size()), module);
  layers_.push_back(std::move(module));
}

Tensor Sequential::forward(const Tensor& x) {
  Tensor y = x;
  for (auto& m : layers_) y = m->forward(y);
  return y;
}

UnaryModule& Sequential::operator[](size_t i) const {
  if (i >= layers_.size())
    throw Error("Sequential: index " + std::to_string(i) + " out of range (size " +
                std::to_string(layers_.size()) + ")");
  return *layers_[i];
}

}  // namespace ipress::nn
