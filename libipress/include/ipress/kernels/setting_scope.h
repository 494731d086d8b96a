#pragma once
// A process-wide kernel setting held for a scope (tests, benchmarks): SettingScope<T, Get, Set>
// sets the value on construction and restores the previous one on destruction. The settings'
// headers name their own (kernels::MatmulPrecisionScope, kernels::ConvAlgorithmScope).

namespace ipress::kernels {

template <class T, T (*Get)(), void (*Set)(T)>
class SettingScope {
 public:
  explicit SettingScope(T value) : previous_(Get()) { Set(value); }
  ~SettingScope() { Set(previous_); }
  SettingScope(const SettingScope&) = delete;
  SettingScope& operator=(const SettingScope&) = delete;

 private:
  T previous_;
};

}  // namespace ipress::kernels
