// The JSON configurations inside checkpoints (ipress.model_config of an AST and of a policy) and a
// Hugging Face config.json beside imported AST weights. What parses must also validate or throw.
#include "fuzz_support.h"
#include "ipress/diffusion/policy.h"
#include "ipress/io/ast_import.h"
#include "ipress/nn/ast.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace ipress;
  const std::string text(reinterpret_cast<const char*>(data), size);
  fuzz::run_expecting_clean_errors("", [&] { nn::AstConfig::from_json(text).validate(); });
  fuzz::run_expecting_clean_errors("", [&] { (void)diffusion::PolicyConfig::from_json(text); });
  const std::string dir = fuzz::scratch_dir();
  fuzz::write_input("config.json", data, size);
  const std::string weights = dir + "/model.safetensors";
  // (names config.json, or model.safetensors beside it, which it reads for the class count)
  fuzz::run_expecting_clean_errors(dir, [&] {
    nn::AstConfig c;
    (void)io::hf_model_config(weights, 298, 128, c);
  });
  return 0;
}
