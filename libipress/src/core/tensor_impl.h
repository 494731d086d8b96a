#pragma once
// Private to libipress: what a Tensor handle points at, and the tape node.
#include <memory>
#include <vector>

#include "ipress/core/autograd.h"
#include "ipress/core/tensor.h"

namespace ipress {
namespace detail {

// A block from the caching allocator; returned to it when the last view dies.
struct Storage {
  float* ptr = nullptr;
  size_t bytes = 0;
  explicit Storage(size_t numel);
  ~Storage();
  Storage(const Storage&) = delete;
  Storage& operator=(const Storage&) = delete;
};

struct Node {
  const char* name = "";
  std::vector<Tensor> inputs;  // undefined where the input needs no gradient
  BackwardFn backward;
  Node() = default;
  // Frees a long chain of nodes iteratively (the default would recurse once per op).
  ~Node();
  Node(const Node&) = delete;
  Node& operator=(const Node&) = delete;
};

struct TensorImpl {
  Shape shape;
  int64_t numel = 0;
  std::shared_ptr<Storage> storage;
  bool requires_grad = false;  // leaf flag set by the user
  std::shared_ptr<Node> grad_fn;
  Tensor grad;
  float* data() const { return storage->ptr; }
};

/// A new tensor of `shape` viewing x's storage (numel must match); no tape history.
Tensor make_view(const Tensor& x, const Shape& shape);

}  // namespace detail
}  // namespace ipress
