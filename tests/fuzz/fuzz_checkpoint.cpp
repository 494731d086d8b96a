// A checkpoint file: the metadata, the model configuration it carries, and the model built from it
// (policies and ASTs, the two kinds `evaluate`, `features` and `finetune-ast --resume` load from
// files users pass around).
#include "fuzz_support.h"
#include "ipress/ast/click_detector.h"
#include "ipress/diffusion/policy.h"
#include "ipress/io/checkpoint.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace ipress;
  const std::string path = fuzz::write_input("checkpoint.safetensors", data, size);
  fuzz::run_expecting_clean_errors(path, [&] { (void)io::read_checkpoint_meta(path); });
  fuzz::run_expecting_clean_errors(path, [&] { (void)diffusion::load_policy(path); });
  fuzz::run_expecting_clean_errors(path, [&] { (void)ast::load_ast_checkpoint(path); });
  return 0;
}
