#include "interruption.hpp"

#include <sys/prctl.h>
#include <unistd.h>

#include <csignal>
#include <cstdlib>
#include <string>

namespace kerb::cli {

namespace {

std::atomic<bool> g_flag{false};
volatile std::sig_atomic_t g_signal = 0;

extern "C" void on_signal(int signal) {
  g_signal = signal;
  g_flag.store(true);  // lock-free on every target kerb builds for: async-signal-safe
}

}  // namespace

void catch_interruptions() {
  static_assert(std::atomic<bool>::is_always_lock_free);
  for (const int signal : {SIGINT, SIGTERM, SIGHUP}) {
    struct sigaction previous {};
    sigaction(signal, nullptr, &previous);
    if (previous.sa_handler == SIG_IGN) continue;
    struct sigaction action {};
    action.sa_handler = on_signal;
    sigemptyset(&action.sa_mask);
    action.sa_flags = SA_RESETHAND;  // no SA_RESTART: a blocking wait returns with EINTR
    sigaction(signal, &action, nullptr);
  }
}

const std::atomic<bool>& interruption_flag() { return g_flag; }

int interruption_signal() { return g_signal; }

const char* signal_name(int signal) {
  switch (signal) {
    case SIGINT:
      return "SIGINT";
    case SIGTERM:
      return "SIGTERM";
    case SIGHUP:
      return "SIGHUP";
    default:
      return "a signal";
  }
}

void die_with_compare_parent() {
  const char* parent = std::getenv(kCompareParentVariable);
  if (!parent) return;
  ::prctl(PR_SET_PDEATHSIG, SIGTERM);
  // The parent may have ended before the call above: then it is no longer our parent.
  if (std::to_string(::getppid()) != parent) std::raise(SIGTERM);
}

}  // namespace kerb::cli
