// tum_rgbd: RGB-D SLAM (ORB-SLAM3-style tracking + Gaussian mapping) on a TUM RGB-D (or synthetic) sequence.
// Usage: see system/run_args.h or run with --help.
#include "system/rgbd_driver.h"

int main(int argc, char** argv) { return geogs::system::rgbdExampleMain(argc, argv, geogs::DatasetFormat::kTum); }
