#pragma once
// One definition per stage option (STYLE.md 14): each field of a stage's Options struct is written
// once, beside the struct, as a row of an OptionTable: its JSON key (stage records, run.json,
// `pipeline --config`), its command-line flag and help (the subcommand, apps/option_cli.h, and the
// argv of a child process), its role. Everything else is derived from the rows:
//   to_json(v, Scope::Record)  the settings that shape the output (a pipeline stage's fingerprint);
//   to_json(v, Scope::Full)    every keyed field but the View ones (`--print-options`);
//   from_json(v, j, where)     a value from such JSON (unknown keys and wrong types are errors);
//   to_argv(v)                 the arguments that make the subcommand receive v: every flagged
//                              field but View ones, defaults included (but empty texts that are
//                              the default's too), so a child process never depends on the CLI's
//                              defaults equalling the struct's;
//   set_text(v, key, text)     one field from text (`pipeline --set train_policy.lr=3e-4`).
// Roles: Setting shapes the output (recorded Always, or WhenSet: only when it differs from the
// default-constructed struct, for fields added after records existed, so those stay valid); Run is
// what one invocation is given (paths, seeds, threads, resume); View is how it reports (progress),
// never compared or passed on.
// Value types: bool (switches only), int, int64_t, uint64_t, double, std::string, std::vector of
// int64_t / double / std::string (comma-separated on the command line), std::optional of a scalar
// (unset: JSON null, no argument), and enums through name / parse functions.
// Errors: ipress::Error naming the flag (text) or `where: key` (JSON) and what was expected.
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <functional>
#include <limits>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include "ipress/base/error.h"

namespace ipress {

enum class OptionRole { Setting, Run, View };
enum class Recorded { Always, WhenSet };

/// One row of an OptionTable (built by its add functions).
template <class T>
struct OptionField {
  std::string key;   // JSON key; "" for a command-line form only (e.g. --image-size HxW)
  std::string flag;  // "--steps"; "" for a field without a command-line form
  std::string help;
  std::string type;  // INT, NUMBER, TEXT, LIST, or the enum's names
  OptionRole role = OptionRole::Setting;
  Recorded recorded = Recorded::Always;
  bool required = false;   // on the command line
  bool is_switch = false;  // a flag without a value: given, the field takes switch_value
  bool switch_value = true;
  std::function<nlohmann::json(const T&)> get;                  // keyed fields
  std::function<void(T&, const nlohmann::json&)> set;           // throws std::string (the problem)
  std::function<std::optional<std::string>(const T&)> format;   // nullopt: not given (unset optional)
  std::function<void(T&, const std::string&)> parse;            // throws std::string (the problem)
};

namespace option_detail {

template <class V> struct is_vector : std::false_type {};
template <class V> struct is_vector<std::vector<V>> : std::true_type {};
template <class V> struct is_optional : std::false_type {};
template <class V> struct is_optional<std::optional<V>> : std::true_type {};

/// The shortest text that reads back to the same double ("150", "0.001", "1e-05").
inline std::string number_text(double v) {
  char b[64];
  const auto r = std::to_chars(b, b + sizeof b, v);
  return std::string(b, r.ptr);
}

// Scalars: text and JSON both ways; errors are the problem as a std::string.
template <class V>
struct Scalar {
  static const char* type() {
    if constexpr (std::is_same_v<V, std::string>) return "TEXT";
    else if constexpr (std::is_floating_point_v<V>) return "NUMBER";
    else return "INT";
  }
  static std::string text(const V& v) {
    if constexpr (std::is_same_v<V, std::string>) return v;
    else if constexpr (std::is_floating_point_v<V>) return number_text(v);
    else return std::to_string(v);
  }
  static V parse(const std::string& s) {
    if constexpr (std::is_same_v<V, std::string>) {
      return s;
    } else if constexpr (std::is_floating_point_v<V>) {
      char* end = nullptr;
      errno = 0;
      const double d = std::strtod(s.c_str(), &end);
      if (s.empty() || end != s.c_str() + s.size() || errno == ERANGE || !std::isfinite(d))
        throw "expected a finite number, got '" + s + "'";
      return static_cast<V>(d);
    } else {
      char* end = nullptr;
      errno = 0;
      if (std::is_unsigned_v<V> && s.find('-') != std::string::npos) throw "expected an integer >= 0, got '" + s + "'";
      const long long x = std::is_unsigned_v<V> ? 0 : std::strtoll(s.c_str(), &end, 10);
      const unsigned long long u = std::is_unsigned_v<V> ? std::strtoull(s.c_str(), &end, 10) : 0;
      if (s.empty() || end != s.c_str() + s.size() || errno == ERANGE) throw "expected an integer, got '" + s + "'";
      if constexpr (std::is_unsigned_v<V>) {
        if (u > std::numeric_limits<V>::max()) throw "integer out of range: '" + s + "'";
        return static_cast<V>(u);
      } else {
        if (x < std::numeric_limits<V>::min() || x > std::numeric_limits<V>::max())
          throw "integer out of range: '" + s + "'";
        return static_cast<V>(x);
      }
    }
  }
  static nlohmann::json json(const V& v) { return v; }
  static V from_json(const nlohmann::json& j) {
    if constexpr (std::is_same_v<V, std::string>) {
      if (!j.is_string()) throw "expected a string, got " + j.dump();
      return j.get<std::string>();
    } else if constexpr (std::is_floating_point_v<V>) {
      if (!j.is_number()) throw "expected a number, got " + j.dump();
      return j.get<V>();
    } else {
      if (!j.is_number_integer()) throw "expected an integer, got " + j.dump();
      if (j.is_number_unsigned()) {
        const uint64_t u = j.get<uint64_t>();
        if (u > static_cast<uint64_t>(std::numeric_limits<V>::max())) throw "integer out of range: " + j.dump();
        return static_cast<V>(u);
      }
      const int64_t x = j.get<int64_t>();
      if (std::is_unsigned_v<V> && x < 0) throw "expected an integer >= 0, got " + j.dump();
      if (!std::is_unsigned_v<V> && (x < static_cast<int64_t>(std::numeric_limits<V>::min()) ||
                                     x > static_cast<int64_t>(std::numeric_limits<V>::max())))
        throw "integer out of range: " + j.dump();
      return static_cast<V>(x);
    }
  }
};

// A field's value type V: scalars, vectors of scalars, optionals of scalars.
template <class V>
struct Codec {
  static const char* type() {
    if constexpr (is_vector<V>::value) return "LIST";
    else if constexpr (is_optional<V>::value) return Scalar<typename V::value_type>::type();
    else return Scalar<V>::type();
  }
  static std::optional<std::string> text(const V& v) {
    if constexpr (is_vector<V>::value) {
      std::string s;
      for (const auto& x : v) s += (s.empty() ? "" : ",") + Scalar<typename V::value_type>::text(x);
      return s;
    } else if constexpr (is_optional<V>::value) {
      if (!v) return std::nullopt;
      return Scalar<typename V::value_type>::text(*v);
    } else {
      return Scalar<V>::text(v);
    }
  }
  static V parse(const std::string& s) {
    if constexpr (is_vector<V>::value) {
      V out;
      size_t start = 0;
      while (start <= s.size() && !s.empty()) {
        const size_t comma = s.find(',', start);
        const std::string item = s.substr(start, comma == std::string::npos ? std::string::npos : comma - start);
        out.push_back(Scalar<typename V::value_type>::parse(item));
        if (comma == std::string::npos) break;
        start = comma + 1;
      }
      return out;
    } else if constexpr (is_optional<V>::value) {
      return Scalar<typename V::value_type>::parse(s);
    } else {
      return Scalar<V>::parse(s);
    }
  }
  static nlohmann::json json(const V& v) {
    if constexpr (is_optional<V>::value) return v ? nlohmann::json(*v) : nlohmann::json(nullptr);
    else return nlohmann::json(v);
  }
  static V from_json(const nlohmann::json& j) {
    if constexpr (is_vector<V>::value) {
      if (!j.is_array()) throw "expected a list, got " + j.dump();
      V out;
      for (const auto& x : j) out.push_back(Scalar<typename V::value_type>::from_json(x));
      return out;
    } else if constexpr (is_optional<V>::value) {
      if (j.is_null()) return std::nullopt;
      return Scalar<typename V::value_type>::from_json(j);
    } else {
      return Scalar<V>::from_json(j);
    }
  }
};

}  // namespace option_detail

/// How much of a value to_json writes.
enum class OptionScope { Record, Full };

template <class T>
class OptionTable {
 public:
  /// command: the subcommand these options belong to ("train-policy").
  explicit OptionTable(std::string command) : command_(std::move(command)) {}
  const std::string& command() const { return command_; }
  const std::vector<OptionField<T>>& fields() const { return fields_; }

  /// A field by member pointer (key "" or flag "" when it has no JSON / command-line form).
  template <class V>
  OptionTable& add(std::string key, std::string flag, V T::*member, std::string help) {
    return add_nested(std::move(key), std::move(flag), [member](T& t) -> V& { return t.*member; }, std::move(help));
  }
  /// A field reached through access(T&) -> V& (members of nested structs).
  template <class F>
  OptionTable& add_nested(std::string key, std::string flag, F access, std::string help) {
    using V = std::remove_reference_t<std::invoke_result_t<F, T&>>;
    using C = option_detail::Codec<V>;
    OptionField<T> f = make(std::move(key), std::move(flag), std::move(help), C::type());
    f.get = [access](const T& t) { return C::json(access(const_cast<T&>(t))); };
    f.set = [access](T& t, const nlohmann::json& j) { access(t) = C::from_json(j); };
    f.format = [access](const T& t) { return C::text(access(const_cast<T&>(t))); };
    f.parse = [access](T& t, const std::string& s) { access(t) = C::parse(s); };
    fields_.push_back(std::move(f));
    return *this;
  }
  /// A boolean given as a bare flag: given, the field becomes `value` ("--resume" sets true,
  /// "--no-probe" false).
  OptionTable& add_switch(std::string key, std::string flag, bool T::*member, bool value, std::string help) {
    OptionField<T> f = make(std::move(key), std::move(flag), std::move(help), "");
    f.is_switch = true;
    f.switch_value = value;
    f.get = [member](const T& t) { return nlohmann::json(t.*member); };
    f.set = [member](T& t, const nlohmann::json& j) {
      if (!j.is_boolean()) throw "expected true or false, got " + j.dump();
      t.*member = j.get<bool>();
    };
    f.format = [member, value](const T& t) { return t.*member == value ? std::optional<std::string>("") : std::nullopt; };
    f.parse = [member, value](T& t, const std::string&) { t.*member = value; };
    fields_.push_back(std::move(f));
    return *this;
  }
  /// An enum, written as its name (name(E) -> string, parse(string) -> E throwing Error).
  template <class E, class Name, class Parse>
  OptionTable& add_enum(std::string key, std::string flag, E T::*member, Name name, Parse parse, std::string names,
                        std::string help) {
    OptionField<T> f = make(std::move(key), std::move(flag), std::move(help), std::move(names));
    f.get = [member, name](const T& t) { return nlohmann::json(std::string(name(t.*member))); };
    f.set = [member, parse](T& t, const nlohmann::json& j) {
      if (!j.is_string()) throw "expected a name, got " + j.dump();
      t.*member = parse_enum(parse, j.get<std::string>());
    };
    f.format = [member, name](const T& t) { return std::optional<std::string>(std::string(name(t.*member))); };
    f.parse = [member, parse](T& t, const std::string& s) { t.*member = parse_enum(parse, s); };
    fields_.push_back(std::move(f));
    return *this;
  }
  /// A command-line form of other fields (no JSON key): format(T) -> text, parse(T&, text).
  OptionTable& add_form(std::string flag, std::function<std::string(const T&)> format,
                        std::function<void(T&, const std::string&)> parse, std::string type, std::string help) {
    OptionField<T> f = make("", std::move(flag), std::move(help), std::move(type));
    f.format = [format](const T& t) { return std::optional<std::string>(format(t)); };
    f.parse = std::move(parse);
    fields_.push_back(std::move(f));
    return *this;
  }

  // Modifiers of the field added last.
  OptionTable& role(OptionRole r) { return fields_.back().role = r, *this; }
  OptionTable& run() { return role(OptionRole::Run); }
  OptionTable& view() { return role(OptionRole::View); }
  OptionTable& when_set() { return fields_.back().recorded = Recorded::WhenSet, *this; }
  OptionTable& required() { return fields_.back().required = true, *this; }

  nlohmann::json to_json(const T& v, OptionScope scope = OptionScope::Record) const {
    nlohmann::json j = nlohmann::json::object();
    const T defaults{};
    for (const auto& f : fields_) {
      if (f.key.empty() || f.role == OptionRole::View) continue;
      if (scope == OptionScope::Record && f.role != OptionRole::Setting) continue;
      nlohmann::json x = f.get(v);
      if (scope == OptionScope::Record && f.recorded == Recorded::WhenSet && x == f.get(defaults)) continue;
      j[f.key] = std::move(x);
    }
    return j;
  }

  /// Sets the fields j names (others keep their value). where: the file or context for messages.
  /// Record scope: only Setting fields may appear.
  void from_json(T& v, const nlohmann::json& j, const std::string& where, OptionScope scope = OptionScope::Record) const {
    if (!j.is_object()) throw Error(where + ": expected an object of " + command_ + " options, got " + j.dump());
    for (const auto& [key, value] : j.items()) {
      const OptionField<T>* f = find(key);
      if (!f || f->role == OptionRole::View || (scope == OptionScope::Record && f->role != OptionRole::Setting))
        throw Error(where + ": " + key + ": not a " + command_ + " setting (known: " + keys(scope) + ")");
      try {
        f->set(v, value);
      } catch (const std::string& problem) {
        throw Error(where + ": " + key + ": " + problem);
      }
    }
  }

  /// The arguments (after the subcommand's name) that give the subcommand v.
  std::vector<std::string> to_argv(const T& v) const {
    std::vector<std::string> a;
    const T defaults{};
    for (const auto& f : fields_) {
      if (f.flag.empty() || f.role == OptionRole::View) continue;
      const std::optional<std::string> text = f.format(v);
      if (!text) continue;
      // An empty value that is also the default (no --ast for a strategy without one) is left out.
      if (!f.is_switch && text->empty() && f.format(defaults) == text) continue;
      a.push_back(f.flag);
      if (!f.is_switch) a.push_back(*text);
    }
    return a;
  }

  /// Sets one Setting field by key from text (as its flag would take it).
  void set_text(T& v, const std::string& key, const std::string& text, const std::string& where) const {
    const OptionField<T>* f = find(key);
    if (!f || f->role != OptionRole::Setting)
      throw Error(where + ": " + key + ": not a " + command_ + " setting (known: " + keys(OptionScope::Record) + ")");
    try {
      if (f->is_switch) {
        if (text != "true" && text != "false") throw std::string("expected true or false, got '" + text + "'");
        f->set(v, nlohmann::json(text == "true"));
      } else {
        f->parse(v, text);
      }
    } catch (const std::string& problem) {
      throw Error(where + ": " + key + ": " + problem);
    }
  }

  /// Parses text for a flagged field (apps/option_cli.h); Error names the flag.
  void parse_flag(const OptionField<T>& f, T& v, const std::string& text) const {
    try {
      f.parse(v, text);
    } catch (const std::string& problem) {
      throw Error(f.flag + ": " + problem);
    }
  }

 private:
  static OptionField<T> make(std::string key, std::string flag, std::string help, std::string type) {
    OptionField<T> f;
    f.key = std::move(key);
    f.flag = std::move(flag);
    f.help = std::move(help);
    f.type = std::move(type);
    return f;
  }
  template <class Parse>
  static auto parse_enum(const Parse& parse, const std::string& s) {
    try {
      return parse(s);
    } catch (const Error& e) {
      throw std::string(e.what());
    }
  }
  const OptionField<T>* find(const std::string& key) const {
    for (const auto& f : fields_)
      if (!f.key.empty() && f.key == key) return &f;
    return nullptr;
  }
  std::string keys(OptionScope scope) const {
    std::string s;
    for (const auto& f : fields_)
      if (!f.key.empty() && f.role != OptionRole::View && (scope == OptionScope::Full || f.role == OptionRole::Setting))
        s += (s.empty() ? "" : ", ") + f.key;
    return s;
  }

  std::string command_;
  std::vector<OptionField<T>> fields_;
};

}  // namespace ipress
