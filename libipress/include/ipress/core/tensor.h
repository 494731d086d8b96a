#pragma once
// ipress::Tensor: a float32, contiguous, row-major array of up to kMaxDims dimensions with
// shared storage (copying a Tensor shares its data, as in PyTorch) and autograd-lite state.
//
// - A default-constructed Tensor is *undefined* (defined() == false); every accessor except
//   defined() throws ipress::Error on it.
// - Storage comes from a caching allocator (core/allocator.h): 64-byte aligned, reused across
//   steps. empty() does NOT zero; zeros()/full() do.
// - Autograd: a leaf with requires_grad() gets gradients in grad() after backward(); they
//   ACCUMULATE across backward() calls until zero_grad(). Op outputs computed while grad mode
//   is on (see NoGradGuard in core/autograd.h) from inputs that require grad hold a tape node;
//   their requires_grad() is true and is_leaf() false. Ops live in core/ops.h.
// - Raw-data mutation (data(), fill_, copy_) is not recorded on the tape: use it for
//   initialisation, optimiser updates and loading, not inside differentiated code.
#include <cstdint>
#include <initializer_list>
#include <memory>
#include <string>
#include <vector>

namespace ipress {

class Generator;

constexpr int kMaxDims = 6;  // 5 is what models need; one spare for reshapes inside ops.

/// A small inline shape: up to kMaxDims int64 extents. Shape{} is a scalar (numel 1).
class Shape {
 public:
  Shape() = default;
  Shape(std::initializer_list<int64_t> dims);
  Shape(const std::vector<int64_t>& dims);  // NOLINT: implicit on purpose
  template <class It>
  Shape(It first, It last) {
    for (; first != last; ++first) push_back(*first);
  }

  int64_t size() const { return n_; }  // number of dims
  bool empty() const { return n_ == 0; }
  int64_t operator[](int64_t i) const { return d_[i]; }  // unchecked, 0 <= i < size()
  int64_t& operator[](int64_t i) { return d_[i]; }
  const int64_t* begin() const { return d_; }
  const int64_t* end() const { return d_ + n_; }
  int64_t back() const { return d_[n_ - 1]; }
  void push_back(int64_t v);  // throws ipress::Error beyond kMaxDims
  int64_t numel() const;      // product of extents (1 for a scalar)
  std::vector<int64_t> vec() const { return std::vector<int64_t>(begin(), end()); }
  std::string str() const;  // "(2,3)"; "()" for a scalar

  bool operator==(const Shape& o) const;
  bool operator!=(const Shape& o) const { return !(*this == o); }

 private:
  int64_t d_[kMaxDims] = {};
  int n_ = 0;
};

namespace detail {
struct TensorImpl;
struct Node;
}  // namespace detail

class Tensor {
 public:
  Tensor() = default;  // undefined

  bool defined() const { return impl_ != nullptr; }
  const Shape& shape() const;
  int64_t ndim() const;
  /// Extent of dim i; negative i counts from the end (dim(-1) is the last). Throws if out of range.
  int64_t dim(int64_t i) const;
  int64_t numel() const;
  float* data();
  const float* data() const;
  std::vector<float> to_vector() const;
  /// Element at a full multi-index (bounds checked; for tests and small lookups, not loops).
  float at(std::initializer_list<int64_t> index) const;
  /// The only element of a one-element tensor; throws naming the shape otherwise.
  float item() const;

  /// A new tensor with its own storage and the same values (not on the tape, requires_grad false).
  Tensor clone() const;
  /// Copy src's values into this tensor's storage (shapes must be equal). Not recorded on the tape.
  Tensor& copy_(const Tensor& src);
  Tensor& fill_(float value);

  // ---- autograd -------------------------------------------------------------------------
  /// True for leaves marked with set_requires_grad(true) and for outputs on the tape.
  bool requires_grad() const;
  /// Marks a leaf; throws on a non-leaf (detach() it first). Returns *this for chaining.
  Tensor& set_requires_grad(bool on = true);
  bool is_leaf() const;
  /// Accumulated gradient of a leaf (same shape), or an undefined Tensor if none yet.
  Tensor grad() const;
  /// Replace the stored gradient (undefined to clear); shape must match. For optimisers/tools.
  void set_grad(const Tensor& g);
  /// Drop the gradient (grad() becomes undefined, as PyTorch's zero_grad(set_to_none=True)).
  void zero_grad();
  /// Backpropagate from a one-element output (seed 1). Throws naming the shape otherwise.
  void backward() const;
  /// Backpropagate with an explicit seed gradient of this tensor's shape.
  void backward(const Tensor& grad_output) const;
  /// Same storage, no tape history, requires_grad false.
  Tensor detach() const;
  /// Name of the op that produced this tensor ("" for leaves), for messages and debugging.
  std::string op_name() const;

  /// True if both handles refer to the same tensor object (not merely equal values).
  bool is_same(const Tensor& other) const { return impl_ == other.impl_; }
  /// True if both tensors view the same storage.
  bool shares_storage(const Tensor& other) const;

  // For op implementations (core/autograd.h); not needed by model code.
  explicit Tensor(std::shared_ptr<detail::TensorImpl> impl) : impl_(std::move(impl)) {}
  const std::shared_ptr<detail::TensorImpl>& impl() const { return impl_; }

 private:
  const detail::TensorImpl& checked(const char* what) const;
  detail::TensorImpl& checked(const char* what);
  std::shared_ptr<detail::TensorImpl> impl_;
};

// ---- factories (all return leaves with requires_grad false) ------------------------------
Tensor empty(const Shape& shape);  // uninitialised values
Tensor zeros(const Shape& shape);
Tensor ones(const Shape& shape);
Tensor full(const Shape& shape, float value);
Tensor zeros_like(const Tensor& t);
Tensor ones_like(const Tensor& t);
Tensor empty_like(const Tensor& t);
/// values.size() must equal shape.numel(); throws naming both otherwise.
Tensor from_vector(const std::vector<float>& values, const Shape& shape);
/// 1-D tensor of values.
Tensor from_vector(const std::vector<float>& values);
Tensor scalar_tensor(float value);  // shape ()
/// Normal(mean, stddev) samples in row-major order from gen.
Tensor randn(const Shape& shape, Generator& gen, float mean = 0.f, float stddev = 1.f);
/// Uniform [lo, hi) samples in row-major order from gen.
Tensor uniform(const Shape& shape, float lo, float hi, Generator& gen);
/// 1-D [0, 1, ..., n-1] and [start, start+step, ...) < end (step != 0).
Tensor arange(int64_t n);
Tensor arange(float start, float end, float step = 1.f);

/// "(2,3)"-style text of a tensor's shape ("undefined" for an undefined tensor).
std::string shape_str(const Tensor& t);

}  // namespace ipress
