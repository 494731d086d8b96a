// Fixture of the layering test: nn reaching the signal layer beside it must be reported.
#include "ipress/core/tensor.h"
#include "ipress/audio/fbank.h"
