// Ctrl-C handling: the first SIGINT (or SIGTERM) sets a flag that the driver polls between frames,
// so that tracking and mapping stop cleanly and everything that exists is saved. The handler
// then restores the default action, so a second Ctrl-C kills the process at once.
#pragma once

namespace geogs::system {

/// Installs the handlers (idempotent). Not thread-safe against concurrent installs.
void installStopSignalHandlers();
/// True once a stop was requested (by a signal or by requestStop()).
bool stopRequested();
/// Sets the flag as a signal would (tests, programmatic stop).
void requestStop();
/// Clears the flag (tests).
void clearStopRequest();

}  // namespace geogs::system
