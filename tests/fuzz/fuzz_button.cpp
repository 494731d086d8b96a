// A button type file (datasets/buttons/<name>.json: mechanics and click sound) and a click sound
// on its own, as `collect --button-file` reads them.
#include "fuzz_support.h"
#include "ipress/audio/microphone.h"
#include "ipress/sim/button.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace ipress;
  const std::string text(reinterpret_cast<const char*>(data), size);
  fuzz::run_expecting_clean_errors("fuzz_button.json", [&] {
    const sim::ButtonType b = sim::parse_button_type(text, "fuzz", "fuzz_button.json");
    (void)sim::button_force_n(b.mechanics, 0.5 * b.mechanics.max_travel_m);
  });
  fuzz::run_expecting_clean_errors("fuzz_sound.json", [&] { (void)audio::parse_click_sound(text, "fuzz_sound.json"); });
  return 0;
}
