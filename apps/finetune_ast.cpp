// ipress finetune-ast: the binary click detector from button-state labels (ast/click_detector.h;
// its flags are ast::finetune_options()).
#include "commands.h"
#include "ipress/ast/click_detector.h"
#include "option_cli.h"

namespace ipress::apps {

void add_finetune_ast_command(CLI::App& app) {
  auto o = std::make_shared<ast::FinetuneOptions>();
  CLI::App* sub = app.add_subcommand("finetune-ast", "fine-tune the AST click detector on button-state labels");
  const auto print = add_table_options(sub, o, ast::finetune_options());
  sub->callback([o, print]() {
    if (*print) return print_options(*o, ast::finetune_options());
    ast::finetune_ast(*o);
  });
}

}  // namespace ipress::apps
