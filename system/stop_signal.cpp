#include "system/stop_signal.h"

#include <csignal>

namespace geogs::system {
namespace {

// sig_atomic_t + volatile is what a signal handler may portably write (C++17 [support.signal]);
// it holds the number of the signal that asked for the stop (kProgrammaticStop for requestStop()).
volatile std::sig_atomic_t g_stop = 0;
constexpr std::sig_atomic_t kProgrammaticStop = SIGINT;  // requestStop() behaves like Ctrl-C

extern "C" void onStopSignal(int sig) {
  if (g_stop == 0) g_stop = sig;
  std::signal(sig, SIG_DFL);  // a second Ctrl-C (or SIGTERM) terminates immediately
}

}  // namespace

void installStopSignalHandlers() {
  std::signal(SIGINT, onStopSignal);
  std::signal(SIGTERM, onStopSignal);
}
bool stopRequested() { return g_stop != 0; }
int stopSignal() { return static_cast<int>(g_stop); }
int stopExitCode() { return g_stop != 0 ? 128 + static_cast<int>(g_stop) : 0; }
void requestStop() {
  if (g_stop == 0) g_stop = kProgrammaticStop;
}
void clearStopRequest() { g_stop = 0; }

}  // namespace geogs::system
