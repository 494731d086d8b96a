#pragma once
// Parameter-free modules wrapping the ops of core/ops.h (so they can sit in a Sequential and
// keep PyTorch's child indices): ReLU, GELU (exact erf), Mish, SiLU, Tanh, Sigmoid, Identity,
// Flatten, and Dropout (own seeded Generator; active only in training mode).
#include "ipress/base/rng.h"
#include "ipress/nn/module.h"

namespace ipress::nn {

class ReLU : public UnaryModule {
 public:
  std::string type_name() const override { return "ReLU"; }
  Tensor forward(const Tensor& x) override;
};

class GELU : public UnaryModule {
 public:
  std::string type_name() const override { return "GELU"; }
  Tensor forward(const Tensor& x) override;
};

class Mish : public UnaryModule {
 public:
  std::string type_name() const override { return "Mish"; }
  Tensor forward(const Tensor& x) override;
};

class SiLU : public UnaryModule {
 public:
  std::string type_name() const override { return "SiLU"; }
  Tensor forward(const Tensor& x) override;
};

class Tanh : public UnaryModule {
 public:
  std::string type_name() const override { return "Tanh"; }
  Tensor forward(const Tensor& x) override;
};

class Sigmoid : public UnaryModule {
 public:
  std::string type_name() const override { return "Sigmoid"; }
  Tensor forward(const Tensor& x) override;
};

class Identity : public UnaryModule {
 public:
  std::string type_name() const override { return "Identity"; }
  Tensor forward(const Tensor& x) override { return x; }
};

/// Merges dims start_dim..end_dim (PyTorch's nn.Flatten defaults: 1..-1).
class Flatten : public UnaryModule {
 public:
  explicit Flatten(int64_t start_dim = 1, int64_t end_dim = -1) : start_(start_dim), end_(end_dim) {}
  std::string type_name() const override { return "Flatten"; }
  Tensor forward(const Tensor& x) override;

 private:
  int64_t start_, end_;
};

class Dropout : public UnaryModule {
 public:
  /// 0 <= p < 1; the mask stream is Generator(seed).
  explicit Dropout(float p = 0.5f, uint64_t seed = 0);
  std::string type_name() const override { return "Dropout"; }
  Tensor forward(const Tensor& x) override;
  float p() const { return p_; }

 private:
  float p_;
  Generator gen_;
};

}  // namespace ipress::nn
