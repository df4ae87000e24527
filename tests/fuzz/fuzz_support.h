// Fuzz-target support: inputs that a loader reads from a path go through a scratch file of this process
// (rewritten per input), and a target states what exceptions are the loader's documented
// refusals; anything else (a crash, a sanitizer report, another exception) is a finding.
#pragma once

#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>

namespace ttvla::fuzz {

// This process's scratch folder, in memory (/dev/shm) where there is one (on a disk, writing each
// input took more time than parsing it); removed at exit with what the loaders wrote beside the
// input (a recovered recording, a rewritten ledger).
inline const std::string& scratch_dir() {
  // Never destroyed: the exit handler runs after the destructors of statics made before it.
  static const std::string* const dir = [] {
    auto* d = new std::string(std::string(access("/dev/shm", W_OK) == 0 ? "/dev/shm" : "/tmp") + "/ttvla-fuzz-" +
                              std::to_string(getpid()));
    std::filesystem::create_directories(*d);
    std::atexit([] {
      std::error_code ignored;
      std::filesystem::remove_all(scratch_dir(), ignored);
    });
    return d;
  }();
  return *dir;
}

// Writes the input to the scratch file `name` and returns its path.
inline const std::string& as_file(const uint8_t* data, size_t size, const char* name) {
  static const std::string path = scratch_dir() + "/" + name;
  std::ofstream(path, std::ios::binary | std::ios::trunc).write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
  return path;
}

}  // namespace ttvla::fuzz
