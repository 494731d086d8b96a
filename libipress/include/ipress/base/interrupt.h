#pragma once
// Stopping a long stage cleanly: Ctrl-C or SIGTERM becomes a stop request that the stages poll at
// safe points (between training steps, batches, episodes). A stage that sees it saves what it can
// (train-policy its state at the current step; finetune-ast keeps its last epoch's checkpoint;
// collect and evaluate their finished parts), lets its temporaries be removed on the way out
// (AtomicOutput) and throws Interrupted, whose message says how to resume. The library never
// installs signal handlers itself: the CLI does (install_stop_handlers), a program embedding
// ipress may call request_stop from its own.
#include <string>

#include "ipress/base/error.h"

namespace ipress {

/// Records a stop request (signal_number: the signal, or any positive number). Async-signal-safe.
void request_stop(int signal_number) noexcept;
/// Whether a stop was requested, and by which signal (0: none).
bool stop_requested() noexcept;
int stop_signal() noexcept;
/// Forgets a stop request (tests; a program that continues after handling one).
void clear_stop_request() noexcept;

/// SIGINT and SIGTERM handlers that call request_stop; a second signal ends the process at once
/// (exit status 128 + signal), for a stage that does not reach a safe point.
void install_stop_handlers();

/// A stage stopped on request. what(): "<stage>: stopped by SIGTERM <where>; <how to resume>".
class Interrupted : public Error {
 public:
  using Error::Error;
};

/// Throws Interrupted naming the stage, where it stopped and how to resume, if a stop was requested.
void throw_if_stop_requested(const std::string& stage, const std::string& where, const std::string& resume);

}  // namespace ipress
