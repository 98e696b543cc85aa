// Fuzz target: the Gaussian mapper's YAML file (gaussian_mapper/mapper_options.cpp, yaml-cpp, no libtorch),
// read through loadGaussianMapperOptions as the programs read it. What it accepts must pass Check().
#include <string>

#include "core/error.h"
#include "gaussian_mapper/mapper_options.h"
#include "tests/fuzz/fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace geogs;
  static const std::string path = fuzz::scratchPath("mapper.yaml");
  fuzz::writeBytes(path, data, size);
  mapper::GaussianMapperOptions options;
  try {
    options = mapper::loadGaussianMapperOptions(path);
  } catch (const InputError&) {
    return 0;
  }
  try {
    options.Check();
  } catch (const InputError& e) {
    fuzz::fuzzFail(std::string("loaded options fail Check(): ") + e.what());
  }
  return 0;
}
