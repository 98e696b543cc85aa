// Ctrl-C handling: the first SIGINT (or SIGTERM) sets a flag that the driver polls between frames and
// the system's monitor polls during the final mapping, so that tracking and mapping stop cleanly and
// everything that exists is saved; the program then exits with 128 + the signal's number (130 for
// SIGINT, 143 for SIGTERM), as a shell reports a process killed by it. The handler restores the default
// action, so a second Ctrl-C kills the process at once.
#pragma once

namespace geogs::system {

/// Installs the handlers (idempotent). Not thread-safe against concurrent installs.
void installStopSignalHandlers();
/// True once a stop was requested (by a signal or by requestStop()).
bool stopRequested();
/// The signal that asked for the stop (SIGINT for requestStop()); 0 when none did.
int stopSignal();
/// 128 + stopSignal() once a stop was requested, else 0: the exit code of an interrupted run.
int stopExitCode();
/// Sets the flag as a signal would (tests, programmatic stop).
void requestStop();
/// Clears the flag (tests).
void clearStopRequest();

}  // namespace geogs::system
