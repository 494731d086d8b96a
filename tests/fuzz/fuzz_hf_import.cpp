// Hugging Face AST weights (model.safetensors of ASTForAudioClassification or ASTModel), as
// `pretrain-ast --import-hf` and `pipeline --import-hf` read them: tensor names, shapes, dtypes,
// position-embedding grids, classifier heads. Loaded into a small AST (1 layer, 16 wide) so that
// a fuzzed file can match it; the model is left unmodified when the import throws.
#include <cstdlib>

#include "fuzz_support.h"
#include "ipress/base/rng.h"
#include "ipress/io/ast_import.h"
#include "ipress/nn/ast.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace ipress;
  static nn::AST* model = [] {
    nn::AstConfig c;
    c.num_layers = 1;
    c.hidden_size = 16;
    c.num_heads = 2;
    c.max_length = 64;
    c.num_mel_bins = 32;
    c.num_classes = 3;
    Generator g(1);
    return new nn::AST(c, g);
  }();
  io::SafetensorsFile file;
  if (!fuzz::run_expecting_clean_errors("fuzz_hf.safetensors",
                                        [&] { file = io::parse_safetensors(data, size, "fuzz_hf.safetensors"); }))
    return 0;
  io::AstImportOptions options;
  options.read_config_json = false;
  fuzz::run_expecting_clean_errors("fuzz_hf.safetensors", [&] { (void)io::load_hf_ast(*model, file, options); });
  return 0;
}
