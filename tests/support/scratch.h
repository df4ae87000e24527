// Scratch paths for tests. ctest runs every test case in its own process, several at once, so a
// fixed name under the temp folder races; every name here carries the process id.
#pragma once

#include <unistd.h>

#include <filesystem>
#include <string>

#include <gtest/gtest.h>

namespace ttvla::test {

// <temp>/ttvla_<pid>_<name>; unique among concurrently running test processes.
inline std::string scratch_path(const std::string& name) {
  return (std::filesystem::path(::testing::TempDir()) /
          ("ttvla_" + std::to_string(::getpid()) + "_" + name))
      .string();
}

}  // namespace ttvla::test
