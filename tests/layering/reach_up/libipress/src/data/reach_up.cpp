// Fixture of the layering test: the data layer reaching up into sim must be reported.
#include "ipress/base/error.h"
#include "ipress/data/dataset.h"
#include "ipress/sim/sim_cell.h"
