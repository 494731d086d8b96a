#include "ipress/core/tensor.h"

#include <algorithm>
#include <cmath>
#include <cstring>

#include "ipress/base/error.h"
#include "ipress/base/rng.h"
#include "ipress/core/allocator.h"
#include "ops_util.h"
#include "tensor_impl.h"

namespace ipress {

// ---- Shape ---------------------------------------------------------------------------------
Shape::Shape(std::initializer_list<int64_t> dims) {
  for (int64_t d : dims) push_back(d);
}

Shape::Shape(const std::vector<int64_t>& dims) {
  for (int64_t d : dims) push_back(d);
}

void Shape::push_back(int64_t v) {
  if (n_ >= kMaxDims) {
    throw Error("Shape: more than " + std::to_string(kMaxDims) + " dims (" + str() + " + " +
                std::to_string(v) + ")");
  }
  d_[n_++] = v;
}

int64_t Shape::numel() const {
  int64_t n = 1;
  for (int i = 0; i < n_; ++i) n *= d_[i];
  return n;
}

std::string Shape::str() const {
  std::string s = "(";
  for (int i = 0; i < n_; ++i) {
    if (i) s += ",";
    s += std::to_string(d_[i]);
  }
  return s + ")";
}

bool Shape::operator==(const Shape& o) const {
  if (n_ != o.n_) return false;
  for (int i = 0; i < n_; ++i)
    if (d_[i] != o.d_[i]) return false;
  return true;
}

// ---- storage -------------------------------------------------------------------------------
namespace detail {

Storage::Storage(size_t numel) : bytes(numel * sizeof(float)) {
  ptr = static_cast<float*>(cached_allocate(bytes));
}

Storage::~Storage() { cached_free(ptr, bytes); }

Tensor make_view(const Tensor& x, const Shape& shape) {
  auto impl = std::make_shared<TensorImpl>();
  impl->shape = shape;
  impl->numel = shape.numel();
  impl->storage = x.impl()->storage;
  return Tensor(std::move(impl));
}

}  // namespace detail

namespace {

Tensor make_tensor(const Shape& shape, const char* op) {
  for (int64_t d : shape) {
    if (d < 0) throw Error(std::string(op) + ": negative extent in shape " + shape.str());
  }
  auto impl = std::make_shared<detail::TensorImpl>();
  impl->shape = shape;
  impl->numel = shape.numel();
  impl->storage = std::make_shared<detail::Storage>(static_cast<size_t>(impl->numel));
  return Tensor(std::move(impl));
}

}  // namespace

// ---- Tensor --------------------------------------------------------------------------------
const detail::TensorImpl& Tensor::checked(const char* what) const {
  if (!impl_) throw Error(std::string(what) + ": tensor is undefined");
  return *impl_;
}

detail::TensorImpl& Tensor::checked(const char* what) {
  if (!impl_) throw Error(std::string(what) + ": tensor is undefined");
  return *impl_;
}

const Shape& Tensor::shape() const { return checked("shape").shape; }
int64_t Tensor::ndim() const { return checked("ndim").shape.size(); }
int64_t Tensor::numel() const { return checked("numel").numel; }

int64_t Tensor::dim(int64_t i) const {
  const Shape& s = checked("dim").shape;
  const int64_t j = i < 0 ? i + s.size() : i;
  if (j < 0 || j >= s.size()) {
    throw Error("dim: index " + std::to_string(i) + " out of range for shape " + s.str());
  }
  return s[j];
}

float* Tensor::data() { return checked("data").data(); }
const float* Tensor::data() const { return checked("data").data(); }

std::vector<float> Tensor::to_vector() const {
  const auto& t = checked("to_vector");
  return std::vector<float>(t.data(), t.data() + t.numel);
}

float Tensor::at(std::initializer_list<int64_t> index) const {
  const auto& t = checked("at");
  if (static_cast<int64_t>(index.size()) != t.shape.size()) {
    throw Error("at: index of " + std::to_string(index.size()) + " dims for shape " +
                t.shape.str());
  }
  int64_t flat = 0, k = 0;
  for (int64_t i : index) {
    if (i < 0 || i >= t.shape[k]) {
      throw Error("at: index " + std::to_string(i) + " out of range in dim " + std::to_string(k) +
                  " of shape " + t.shape.str());
    }
    flat = flat * t.shape[k] + i;
    ++k;
  }
  return t.data()[flat];
}

float Tensor::item() const {
  const auto& t = checked("item");
  if (t.numel != 1) {
    throw Error("item: tensor has shape " + t.shape.str() + " (" + std::to_string(t.numel) +
                " elements); item() needs exactly one");
  }
  return t.data()[0];
}

Tensor Tensor::clone() const {
  const auto& t = checked("clone");
  Tensor out = make_tensor(t.shape, "clone");
  if (t.numel) std::memcpy(out.data(), t.data(), sizeof(float) * t.numel);
  return out;
}

Tensor& Tensor::copy_(const Tensor& src) {
  auto& t = checked("copy_");
  if (!src.defined()) throw Error("copy_: source tensor is undefined");
  if (src.shape() != t.shape) {
    throw Error("copy_: destination shape " + t.shape.str() + " and source shape " +
                src.shape().str() + " differ");
  }
  if (t.numel && t.data() != src.data()) {
    std::memmove(t.data(), src.data(), sizeof(float) * t.numel);
  }
  return *this;
}

Tensor& Tensor::fill_(float value) {
  auto& t = checked("fill_");
  float* d = t.data();
  detail::parallel_for(t.numel, detail::kElementwiseGrain,
                       [d, value](int64_t b, int64_t e) { std::fill(d + b, d + e, value); });
  return *this;
}

bool Tensor::requires_grad() const {
  const auto& t = checked("requires_grad");
  return t.requires_grad || t.grad_fn != nullptr;
}

Tensor& Tensor::set_requires_grad(bool on) {
  auto& t = checked("set_requires_grad");
  if (t.grad_fn) {
    throw Error("set_requires_grad: tensor of shape " + t.shape.str() + " is the output of op '" +
                t.grad_fn->name + "', not a leaf; detach() it first");
  }
  t.requires_grad = on;
  return *this;
}

bool Tensor::is_leaf() const { return checked("is_leaf").grad_fn == nullptr; }

Tensor Tensor::grad() const { return checked("grad").grad; }

void Tensor::set_grad(const Tensor& g) {
  auto& t = checked("set_grad");
  if (g.defined() && g.shape() != t.shape) {
    throw Error("set_grad: gradient shape " + g.shape().str() + " differs from tensor shape " +
                t.shape.str());
  }
  t.grad = g;
}

void Tensor::zero_grad() { checked("zero_grad").grad = Tensor(); }

Tensor Tensor::detach() const {
  const auto& t = checked("detach");
  return detail::make_view(*this, t.shape);
}

std::string Tensor::op_name() const {
  const auto& t = checked("op_name");
  return t.grad_fn ? t.grad_fn->name : "";
}

bool Tensor::shares_storage(const Tensor& other) const {
  return impl_ && other.impl_ && impl_->storage == other.impl_->storage;
}

// ---- factories -----------------------------------------------------------------------------
Tensor empty(const Shape& shape) { return make_tensor(shape, "empty"); }

Tensor zeros(const Shape& shape) { return full(shape, 0.f); }
Tensor ones(const Shape& shape) { return full(shape, 1.f); }

Tensor full(const Shape& shape, float value) {
  Tensor t = make_tensor(shape, "full");
  t.fill_(value);
  return t;
}

Tensor zeros_like(const Tensor& t) { return zeros(t.shape()); }
Tensor ones_like(const Tensor& t) { return ones(t.shape()); }
Tensor empty_like(const Tensor& t) { return empty(t.shape()); }

Tensor from_vector(const std::vector<float>& values, const Shape& shape) {
  if (static_cast<int64_t>(values.size()) != shape.numel()) {
    throw Error("from_vector: " + std::to_string(values.size()) + " values for shape " +
                shape.str() + " (" + std::to_string(shape.numel()) + " elements)");
  }
  Tensor t = make_tensor(shape, "from_vector");
  if (!values.empty()) std::memcpy(t.data(), values.data(), sizeof(float) * values.size());
  return t;
}

Tensor from_vector(const std::vector<float>& values) {
  return from_vector(values, Shape{static_cast<int64_t>(values.size())});
}

Tensor scalar_tensor(float value) { return full(Shape{}, value); }

Tensor randn(const Shape& shape, Generator& gen, float mean, float stddev) {
  Tensor t = make_tensor(shape, "randn");
  float* p = t.data();
  for (int64_t i = 0; i < t.numel(); ++i) p[i] = static_cast<float>(gen.normal(mean, stddev));
  return t;
}

Tensor uniform(const Shape& shape, float lo, float hi, Generator& gen) {
  if (!(hi >= lo)) {
    throw Error("uniform: hi (" + std::to_string(hi) + ") < lo (" + std::to_string(lo) + ")");
  }
  Tensor t = make_tensor(shape, "uniform");
  float* p = t.data();
  for (int64_t i = 0; i < t.numel(); ++i) p[i] = static_cast<float>(gen.uniform(lo, hi));
  return t;
}

Tensor arange(int64_t n) {
  if (n < 0) throw Error("arange: negative length " + std::to_string(n));
  Tensor t = make_tensor(Shape{n}, "arange");
  for (int64_t i = 0; i < n; ++i) t.data()[i] = static_cast<float>(i);
  return t;
}

Tensor arange(float start, float end, float step) {
  if (step == 0.f) throw Error("arange: step is 0");
  const double span = (static_cast<double>(end) - start) / step;
  const int64_t n = span > 0 ? static_cast<int64_t>(std::ceil(span)) : 0;
  Tensor t = make_tensor(Shape{n}, "arange");
  for (int64_t i = 0; i < n; ++i) t.data()[i] = static_cast<float>(start + static_cast<double>(step) * i);
  return t;
}

std::string shape_str(const Tensor& t) { return t.defined() ? t.shape().str() : "undefined"; }

}  // namespace ipress
