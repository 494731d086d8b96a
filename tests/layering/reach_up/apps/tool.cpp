// Fixture of the layering test: the tool may include any layer.
#include "ipress/pipeline/pipeline.h"
#include "ipress/base/error.h"
