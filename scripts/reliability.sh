#!/usr/bin/env bash
# Re-runs every test that guards a row of RELIABILITY.md and prints one line per row (id, status, test).
#   scripts/reliability.sh [BUILD_DIR]     (default build; the CPU build of scripts/test.sh)
set -uo pipefail
cd "$(dirname "$0")/.."
B=${1:-build}
[[ -d $B ]] || { echo "reliability.sh: no build directory $B (run scripts/test.sh first)" >&2; exit 2; }
# Row ids and the tests (ctest names) that guard them: the "guarded by" column of RELIABILITY.md.
ROWS=(
  "O1 EndToEnd.AFailedOutputIsReportedAndTheOthersAreStillWritten"
  "O2 AtomicFile.ReplacesWholeOrNotAtAll AtomicFile.ImageAndTrajectoryWritersGoThroughTheSeam"
  "O3 AtomicFile.FailuresAreCollectedAndTheRestGoesOn AtomicFile.MissingDirectoryNamesTheFile"
  "O5 EndToEnd.AReusedOrBusyOutputDirectoryIsRefused"
  "S1 EndToEnd.CtrlCStopsAndSavesWhatExists"
  "S2 EndToEnd.SigtermDuringTheFinalMappingSavesAndExits143"
  "S4 StopSignal.SigintSetsTheFlagInsteadOfKilling"
  "I1 ImageIO.HeaderSizesAreCheckedBeforeAnyAllocation"
  "I4 PlyIo.ErrorsNameFileAndProblem"
  "I5 CameraFileKeys.MisspeltKeysAreErrorsWithTheLineAndASuggestion CameraFileKeys.UnsupportedOrbSlam3KeysDuplicatesAndOctalAreErrors CameraFileKeys.TheSequenceLoadersReaderChecksToo"
  "I6 MapperOptions.AFileMustNameEverySection"
  "U1 cli_evaluate_trajectory_bad_input_exits_2 cli_evaluate_trajectory_no_rpe_pairs_is_null"
  "U2 cli_evaluate_trajectory_rpe_frames"
  "T1 EndToEnd.ALossThatResetsTheMapKeepsTheEarlierMapsPoses"
  "T2 EndToEnd.ARunWithoutAnyPoseExitsNonZero"
  "T3 EndToEnd.SmallFramesInitialise"
  # Fuzzing: each finding's named test and the replay of its target's seeds and regression inputs (GCC build;
  # F4's undefined behaviour shows only under UBSan: scripts/fuzz.sh). FZ: every target's replay. The libFuzzer
  # runs of the table are scripts/fuzz.sh --time 200 (clang), not part of this script.
  "F1 ImageIO.JpegHuffmanTablesOfMoreThan256CodesAreRefused fuzz_replay_image"
  "F2 CameraFileKeys.YamlExplicitKeysAreErrors fuzz_replay_camera_file"
  "F3 PlyIo.AVertexCountWhoseByteSizeWrapsIsRefused fuzz_replay_ply_header"
  "F4 fuzz_replay_image"
  "F5 PoseOptimization.KeepsPixelOfObservationWithDepthOutlier GlobalBundleAdjustment.RemovesPlantedLoopDrift Ate.ZeroForTransformedCopyAndInvariantToEstimateFrame"
  "FZ fuzz_replay_camera_file fuzz_replay_mapper_options fuzz_replay_trajectory fuzz_replay_dataset_lists fuzz_replay_image fuzz_replay_ply_header"
)
fail=0
for row in "${ROWS[@]}"; do
  read -r id tests <<< "$row"
  regex="^($(echo "$tests" | tr ' ' '|' | sed 's/\./\\./g'))\$"
  if (cd "$B" && ctest -R "$regex" --output-on-failure > "/tmp/geogs_reliability_$id.log" 2>&1); then
    echo "$id  ok    $tests"
  else
    echo "$id  FAIL  $tests   (log: /tmp/geogs_reliability_$id.log)"; fail=1
  fi
done
exit $fail
