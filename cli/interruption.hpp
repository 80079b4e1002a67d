// Clean interruption: SIGINT, SIGTERM and SIGHUP raise a flag that kerb train reads at every
// iteration boundary and kerb compare in its wait for the runs, instead of ending the process
// mid-write. A second signal of the same kind ends the process as usual. And a run that kerb
// compare started ends with it (die_with_compare_parent).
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

/// In a `kerb train` that `kerb compare` started (the environment names the parent's pid): ends
/// this process with SIGTERM when the parent ends, so no run goes on writing into a comparison
/// whose process was killed. Does nothing otherwise.
void die_with_compare_parent();

/// The environment variable through which kerb compare passes its pid to its runs.
inline constexpr const char* kCompareParentVariable = "KERB_COMPARE_PID";

}  // namespace kerb::cli
