// Fuzz-target support: inputs that a loader reads from a path go through a file of this process
// (rewritten per input), and a target states what exceptions are the loader's documented
// refusals; anything else (a crash, a sanitizer report, another exception) is a finding.
#pragma once

#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <fstream>
#include <string>

namespace ttvla::fuzz {

// Writes the input to this process's scratch file for `name` and returns its path.
inline const std::string& as_file(const uint8_t* data, size_t size, const char* name) {
  static const std::string path = "/tmp/ttvla-fuzz-" + std::to_string(getpid()) + "-" + name;
  std::ofstream(path, std::ios::binary | std::ios::trunc).write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
  return path;
}

}  // namespace ttvla::fuzz
