// Where the ttvla executables are: see process.h.
#include "process.h"

#include <cstdlib>
#include <filesystem>

namespace ttvla::cli {

std::string executable_dir() {
  if (const char* dir = std::getenv("TTVLA_BIN_DIR")) return dir;
  return std::filesystem::read_symlink("/proc/self/exe").parent_path().string();
}

}  // namespace ttvla::cli
