// A stand-in for FracH2's CUDA operator library built for another device-matrix API (and, with
// FAKE_NO_VERSION, one without the version entry point): the loader must refuse both by name
// before any C++ object crosses (cli_device_library_other_api, cli_device_library_no_version).
#include <cstdint>
#include <string>

namespace frach2 {
class DeviceMatrix;
struct H2MatrixArrays;
}  // namespace frach2

#ifndef FAKE_NO_VERSION
extern "C" __attribute__((visibility("default"))) void frach2_device_matrix_version(int* api, std::uint64_t* layout) {
  if (api) *api = 1000;  // no FracH2 speaks this
  if (layout) *layout = 42;
}
#endif

extern "C" __attribute__((visibility("default"))) frach2::DeviceMatrix* frach2_create_device_matrix(
    const frach2::H2MatrixArrays*, std::string* error) {
  if (error) *error = "the fake library was called: the loader did not check its version";
  return nullptr;
}
