// Clean interruption: SIGINT, SIGTERM and SIGHUP raise a flag that kerb train reads at every
// iteration boundary and kerb compare in its wait for the runs, instead of ending the process
// mid-write. A second signal of the same kind ends the process as usual.
#pragma once

#include <atomic>

namespace kerb::cli {

/// Installs the handlers for SIGINT, SIGTERM and SIGHUP, except for a signal that was ignored
/// when the process started (as under nohup), which stays ignored.
void catch_interruptions();

/// The flag the handlers raise.
const std::atomic<bool>& interruption_flag();

/// The signal that raised the flag (0: none yet).
int interruption_signal();

/// The signal's name: "SIGINT", "SIGTERM", "SIGHUP", or "a signal" for another.
const char* signal_name(int signal);

}  // namespace kerb::cli
