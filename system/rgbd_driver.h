// The shared main() of the RGB-D example binaries (tum_rgbd, replica_rgbd, sevenscenes_rgbd): the
// three mains only name their dataset format. See run_args.h for the command line.
//
// What a run does: opens the sequence (the camera yaml also supplies the dataset intrinsics, so
// tracker and loader agree), builds a SlamSystem in the requested mode, feeds every frame in the
// caller's thread (paced by timestamps with --realtime), prints the progress line, stops cleanly on
// Ctrl-C, saves everything into <output_dir> and writes summary.json. When the sequence has ground
// truth it prints the ATE of CameraTrajectory_TUM.txt. The last stdout line is summary.json on one
// line, for scripts.
#pragma once

#include <string>

#include "datasets/sequence.h"
#include "system/run_args.h"
#include "system/run_stats.h"

namespace geogs::system {

class RunLiveSource;

/// Runs one sequence as described above. Returns the summary (also written to summary.json).
/// Throws InputError for bad input (files, configs, sizes).
/// `live` (optional): the viewer's view of the run (attached once the system exists, detached before it goes).
RunSummary runRgbdSequence(const RunArgs& args, DatasetFormat format, RunLiveSource* live = nullptr);

/// main() body: parses argv, runs, and maps errors to exit codes (0 ok, 2 bad input or usage,
/// 1 other failure, 130 interrupted by Ctrl-C (or the viewer's window closed) after saving). With --viewer the
/// run goes to a worker thread and the window takes the main thread (system/live_view.h).
int rgbdExampleMain(int argc, char** argv, DatasetFormat format);

}  // namespace geogs::system
