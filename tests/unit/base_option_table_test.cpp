// base/option_table.h: one row per option gives its JSON, its argv and its text form; records
// leave out rows added later at their defaults; bad JSON and text name the key or flag.
#include "ipress/base/option_table.h"

#include <gtest/gtest.h>

#include <random>

#include "support/error_of.h"

namespace {

using ipress::OptionScope;
using ipress::OptionTable;
using json = nlohmann::json;
using ipress::testing::error_of;

enum class Mode { Fast, Slow };
std::string mode_name(Mode m) { return m == Mode::Fast ? "fast" : "slow"; }
Mode parse_mode(const std::string& s) {
  if (s == "fast") return Mode::Fast;
  if (s == "slow") return Mode::Slow;
  throw ipress::Error("unknown mode '" + s + "' (known: fast, slow)");
}

struct Inner {
  double limit_s = 30;
};
struct Opts {
  std::string out;
  int64_t steps = 10;
  uint64_t seed = 0;
  int batch = 8;
  double lr = 1e-4;
  bool resume = false;
  bool probe = true;
  std::vector<int64_t> dims;
  std::vector<double> latencies = {0, 150};
  std::optional<int64_t> cap;
  Mode mode = Mode::Fast;
  Inner inner;
  int height = 240, width = 320;
  int64_t added_later = 0;
  bool quiet = false;
};

const OptionTable<Opts>& table() {
  static const OptionTable<Opts> t = [] {
    OptionTable<Opts> t("demo");
    t.add("out", "--out", &Opts::out, "output").run().required();
    t.add("steps", "--steps", &Opts::steps, "steps");
    t.add("seed", "--seed", &Opts::seed, "seed").run();
    t.add("batch", "--batch", &Opts::batch, "batch");
    t.add("lr", "--lr", &Opts::lr, "lr");
    t.add_switch("resume", "--resume", &Opts::resume, true, "resume").run();
    t.add_switch("probe", "--no-probe", &Opts::probe, false, "no probe");
    t.add("dims", "--dims", &Opts::dims, "dims");
    t.add("latencies", "--latencies", &Opts::latencies, "latencies");
    t.add("cap", "--cap", &Opts::cap, "cap");
    t.add_enum("mode", "--mode", &Opts::mode, mode_name, parse_mode, "fast|slow", "mode");
    t.add_nested("limit_s", "--limit", [](Opts& o) -> double& { return o.inner.limit_s; }, "limit");
    t.add("height", "", &Opts::height, "height");
    t.add("width", "", &Opts::width, "width");
    t.add_form(
        "--size", [](const Opts& o) { return std::to_string(o.height) + "x" + std::to_string(o.width); },
        [](Opts& o, const std::string& s) {
          const size_t x = s.find('x');
          if (x == std::string::npos) throw std::string("must look like HxW, got '" + s + "'");
          o.height = std::stoi(s.substr(0, x));
          o.width = std::stoi(s.substr(x + 1));
        },
        "HxW", "size");
    t.add("added_later", "--added-later", &Opts::added_later, "a row added after records existed").when_set();
    t.add_switch("quiet", "--quiet", &Opts::quiet, true, "quiet").view();
    return t;
  }();
  return t;
}

Opts changed() {
  Opts o;
  o.out = "runs/a b.h5";
  o.steps = 1500;
  o.seed = 18446744073709551615ull;
  o.batch = 32;
  o.lr = 0.1 + 0.2;  // not a short decimal
  o.resume = true;
  o.probe = false;
  o.dims = {16, 32, 64};
  o.latencies = {};
  o.cap = 150;
  o.mode = Mode::Slow;
  o.inner.limit_s = 15;
  o.height = 72;
  o.width = 96;
  o.added_later = 3;
  o.quiet = true;
  return o;
}

// Parses argv as the CLI binding does (apps/option_cli.h): a flag takes the next word unless it
// is a switch.
Opts from_argv(const std::vector<std::string>& argv) {
  Opts o;
  for (size_t i = 0; i < argv.size(); ++i) {
    const ipress::OptionField<Opts>* f = nullptr;
    for (const auto& row : table().fields())
      if (row.flag == argv[i]) f = &row;
    if (!f) throw std::runtime_error("unknown flag " + argv[i]);
    if (f->is_switch) f->parse(o, "");
    else table().parse_flag(*f, o, argv.at(++i));
  }
  return o;
}

TEST(OptionTable, RecordHoldsTheSettingsAndLeavesOutLaterRowsAtTheirDefault) {
  const json d = table().to_json(Opts{});
  EXPECT_EQ(d, json::parse(R"({"steps":10,"batch":8,"lr":0.0001,"probe":true,"dims":[],"latencies":[0.0,150.0],
                               "cap":null,"mode":"fast","limit_s":30.0,"height":240,"width":320})"));
  EXPECT_FALSE(d.contains("added_later"));  // WhenSet at its default
  EXPECT_FALSE(d.contains("seed"));         // a Run row
  const json c = table().to_json(changed());
  EXPECT_EQ(c["added_later"], 3);
  EXPECT_EQ(c["cap"], 150);
  EXPECT_EQ(c["mode"], "slow");
  EXPECT_EQ(c["limit_s"], 15.0);
  // Types are kept: integers stay integers, so records made before keep their exact text.
  EXPECT_EQ(c.dump().find("\"steps\":1500,"), c.dump().find("\"steps\""));
  const json full = table().to_json(changed(), OptionScope::Full);
  EXPECT_EQ(full["seed"], 18446744073709551615ull);
  EXPECT_EQ(full["out"], "runs/a b.h5");
  EXPECT_FALSE(full.contains("quiet"));  // View rows are never compared
}

TEST(OptionTable, JsonAndArgvRoundTripEveryRow) {
  const Opts c = changed();
  Opts back;
  table().from_json(back, table().to_json(c, OptionScope::Full), "test", OptionScope::Full);
  EXPECT_EQ(table().to_json(back, OptionScope::Full), table().to_json(c, OptionScope::Full));
  const std::vector<std::string> argv = table().to_argv(c);
  EXPECT_EQ(table().to_json(from_argv(argv), OptionScope::Full), table().to_json(c, OptionScope::Full));
  // The switches appear at their switch value only, the size through its form, View rows never.
  auto has = [&](const std::string& a) { return std::find(argv.begin(), argv.end(), a) != argv.end(); };
  EXPECT_TRUE(has("--resume"));
  EXPECT_TRUE(has("--no-probe"));
  EXPECT_TRUE(has("72x96"));
  EXPECT_FALSE(has("--quiet"));
  const std::vector<std::string> d = table().to_argv(Opts{});
  auto has_d = [&](const std::string& a) { return std::find(d.begin(), d.end(), a) != d.end(); };
  EXPECT_FALSE(has_d("--resume"));
  EXPECT_FALSE(has_d("--cap"));   // unset optional
  EXPECT_FALSE(has_d("--out"));   // empty text that is the default's
  EXPECT_FALSE(has_d("--dims"));
  EXPECT_TRUE(has_d("--steps"));  // defaults are passed on: a child never relies on its CLI's
}

TEST(OptionTable, NumbersTravelAsTheShortestTextThatReadsBack) {
  std::mt19937_64 gen(7);
  std::uniform_real_distribution<double> u(-12, 12);
  for (int i = 0; i < 2000; ++i) {
    const double x = std::ldexp(u(gen), static_cast<int>(u(gen) * 8));
    const std::string t = ipress::option_detail::number_text(x);
    EXPECT_EQ(std::strtod(t.c_str(), nullptr), x) << t;
  }
  EXPECT_EQ(ipress::option_detail::number_text(150), "150");
  EXPECT_EQ(ipress::option_detail::number_text(0.001), "0.001");
}

TEST(OptionTable, BadInputNamesTheKeyOrFlag) {
  Opts o;
  EXPECT_NE(error_of([&] { table().from_json(o, json{{"steps", "many"}}, "run.json: preset"); })
                .find("run.json: preset: steps: expected an integer, got \"many\""),
            std::string::npos);
  EXPECT_NE(error_of([&] { table().from_json(o, json{{"stpes", 3}}, "r"); }).find("r: stpes: not a demo setting (known: steps"),
            std::string::npos);
  EXPECT_NE(error_of([&] { table().from_json(o, json{{"seed", 3}}, "r"); }).find("seed: not a demo setting"),
            std::string::npos);  // a Run row is not a setting
  EXPECT_NE(error_of([&] { table().from_json(o, json{{"batch", 1e12}}, "r"); }).find("batch: expected an integer"),
            std::string::npos);
  EXPECT_NE(error_of([&] { table().from_json(o, json{{"batch", 4294967296ll}}, "r"); }).find("batch: integer out of range"),
            std::string::npos);
  EXPECT_NE(error_of([&] { table().from_json(o, json{{"mode", "medium"}}, "r"); }).find("mode: unknown mode 'medium'"),
            std::string::npos);
  EXPECT_NE(error_of([&] { table().from_json(o, json::array(), "r"); }).find("r: expected an object"), std::string::npos);
  EXPECT_NE(error_of([&] { from_argv({"--steps", "1e3"}); }).find("--steps: expected an integer, got '1e3'"),
            std::string::npos);
  EXPECT_NE(error_of([&] { from_argv({"--lr", "nan"}); }).find("--lr: expected a finite number, got 'nan'"),
            std::string::npos);
  EXPECT_NE(error_of([&] { from_argv({"--dims", "16,,64"}); }).find("--dims: expected an integer, got ''"),
            std::string::npos);
  EXPECT_NE(error_of([&] { from_argv({"--size", "72by96"}); }).find("--size: must look like HxW"), std::string::npos);
  EXPECT_NE(error_of([&] { table().set_text(o, "probe", "maybe", "--set"); }).find("probe: expected true or false"),
            std::string::npos);
  table().set_text(o, "probe", "false", "--set");
  table().set_text(o, "latencies", "0,50.5", "--set");
  EXPECT_FALSE(o.probe);
  EXPECT_EQ(o.latencies, (std::vector<double>{0, 50.5}));
}

}  // namespace
