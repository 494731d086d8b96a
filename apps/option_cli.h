#pragma once
// A subcommand's CLI11 options made from its OptionTable (base/option_table.h): one option per
// flagged row, its default shown from the value bound at the time of the call, a malformed value
// a command-line error (exit 2) naming the flag; and --print-options, which prints the options
// the stage would run with as JSON (every field but the View ones, as a pipeline records them)
// and exits without running.
#include <CLI/CLI.hpp>
#include <cstdio>
#include <memory>
#include <string>

#include "ipress/base/error.h"
#include "ipress/base/option_table.h"

namespace ipress::apps {

/// Binds every flagged row of table to *options; returns the --print-options switch.
template <class T>
std::shared_ptr<bool> add_table_options(CLI::App* sub, const std::shared_ptr<T>& options, const OptionTable<T>& table) {
  for (const OptionField<T>& f : table.fields()) {
    if (f.flag.empty()) continue;
    const OptionField<T>* field = &f;  // the table is static: its rows outlive the app
    if (f.is_switch) {
      sub->add_flag(f.flag, [options, field](int64_t) { field->parse(*options, ""); }, f.help);
      continue;
    }
    CLI::Option* o = sub->add_option(
        f.flag,
        [options, field, &table](const CLI::results_t& r) {
          try {
            table.parse_flag(*field, *options, r.back());
          } catch (const Error& e) {
            throw CLI::ValidationError(e.what());
          }
          return true;
        },
        f.help);
    o->type_name(f.type);
    o->expected(1);
    if (f.required) o->required();
    else if (const auto text = f.format(*options); text && !text->empty()) o->default_str(*text);
  }
  auto print = std::make_shared<bool>(false);
  sub->add_flag("--print-options", *print,
                "print the options this command would run with (JSON, as a pipeline run records them) and exit");
  return print;
}

/// Prints the options of a --print-options call.
template <class T>
void print_options(const T& options, const OptionTable<T>& table) {
  std::printf("%s\n", table.to_json(options, OptionScope::Full).dump(2).c_str());
}

}  // namespace ipress::apps
