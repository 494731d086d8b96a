// ipress pretrain-ast: the generic AST encoder (ast/ast_pretrain.h; its flags are
// ast::pretrain_options()).
#include "commands.h"
#include "ipress/ast/ast_pretrain.h"
#include "option_cli.h"

namespace ipress::apps {

void add_pretrain_ast_command(CLI::App& app) {
  auto o = std::make_shared<ast::PretrainOptions>();
  CLI::App* sub = app.add_subcommand("pretrain-ast", "train the generic audio encoder -> ast_generic.safetensors");
  const auto print = add_table_options(sub, o, ast::pretrain_options());
  sub->callback([o, print]() {
    if (*print) return print_options(*o, ast::pretrain_options());
    ast::pretrain_ast(*o);
  });
}

}  // namespace ipress::apps
