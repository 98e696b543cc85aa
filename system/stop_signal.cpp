#include "system/stop_signal.h"

#include <csignal>

namespace geogs::system {
namespace {

// sig_atomic_t + volatile is what a signal handler may portably write (C++17 [support.signal]);
// lock-free std::atomic<bool> would also do, but this needs no argument.
volatile std::sig_atomic_t g_stop = 0;

extern "C" void onStopSignal(int sig) {
  g_stop = 1;
  std::signal(sig, SIG_DFL);  // a second Ctrl-C terminates immediately
}

}  // namespace

void installStopSignalHandlers() {
  std::signal(SIGINT, onStopSignal);
  std::signal(SIGTERM, onStopSignal);
}
bool stopRequested() { return g_stop != 0; }
void requestStop() { g_stop = 1; }
void clearStopRequest() { g_stop = 0; }

}  // namespace geogs::system
