#pragma once

#include <string>

namespace ipress::apps {

/// Re-executes the process with OMP_WAIT_POLICY=PASSIVE unless the variable is already set.
/// Call first thing in main(); returns normally when nothing needs doing (or exec failed).
void ensure_passive_omp_wait(char** argv);

/// The running ipress executable's absolute path (for child processes), "" if unknown.
std::string self_executable();

/// This process's command line (/proc/self/cmdline), arguments shell-quoted where needed, for
/// provenance records; "" if unknown.
std::string command_line();

}  // namespace ipress::apps
