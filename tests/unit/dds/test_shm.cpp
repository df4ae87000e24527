// clean_shared_memory() on a scratch directory laid out like /dev/shm: leftovers of dead
// processes go, files of live (or just starting) processes stay.
#include <gtest/gtest.h>

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <set>

#include "ttvla/dds/shm.h"

namespace fs = std::filesystem;
using ttvla::dds::clean_shared_memory;

namespace {

class ShmClean : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("ttvla_shm_test_" + std::to_string(::getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }

  // Creates a file whose last write is an hour ago (old enough to be judged).
  fs::path make(const std::string& name, bool old = true) {
    const fs::path path = dir_ / name;
    std::ofstream(path) << "x";
    if (old) fs::last_write_time(path, fs::file_time_type::clock::now() - std::chrono::hours(1));
    return path;
  }

  static std::string guid_name(unsigned pid_bits) {
    char name[128];
    std::snprintf(name, sizeof name, "fast_datasharing_01.0f.78.fd.%02x.%02x.c0.f6.00.00.00.00_0.0.1.3", pid_bits & 0xff,
                  (pid_bits >> 8) & 0xff);
    return name;
  }

  // Low 16 pid bits that no live process has.
  static unsigned dead_pid_bits() {
    std::set<unsigned> live;
    for (const auto& e : fs::directory_iterator("/proc")) {
      const std::string n = e.path().filename().string();
      if (!n.empty() && n.find_first_not_of("0123456789") == std::string::npos) live.insert(std::stoul(n) & 0xffff);
    }
    for (unsigned bits = 0xfff0; bits > 0; --bits)
      if (!live.count(bits)) return bits;
    return 0;
  }

  fs::path dir_;
};

}  // namespace

TEST_F(ShmClean, RemovesUnlockedSegmentsWithTheirLocks) {
  make("fastrtps_0123456789abcdef");
  make("fastrtps_0123456789abcdef_el");
  const auto result = clean_shared_memory(dir_.string());
  EXPECT_EQ(result.removed_files.size(), 2u);
  EXPECT_TRUE(fs::is_empty(dir_));
}

// Live peers keep the ports they sent to mapped, listener or not: removing one would cut them off
// from the next participant with that id (shm.h). Ports of dead listeners and orphan ports stay.
TEST_F(ShmClean, LeavesPortsToFastDds) {
  make("fastrtps_port7777");
  make("fastrtps_port7777_el");  // its listener died
  make("sem.fastrtps_port7777_mutex");
  make("fastrtps_port26660");  // its listener exited
  make("sem.fastrtps_port26660_mutex");
  EXPECT_TRUE(clean_shared_memory(dir_.string()).removed_files.empty());
  EXPECT_EQ(std::distance(fs::directory_iterator(dir_), fs::directory_iterator()), 5);
}

TEST_F(ShmClean, KeepsSegmentsWhoseLockIsHeld) {
  make("fastrtps_fedcba9876543210");
  const fs::path lock = make("fastrtps_fedcba9876543210_el");
  const int fd = ::open(lock.c_str(), O_RDONLY);
  ASSERT_GE(fd, 0);
  ASSERT_EQ(::flock(fd, LOCK_SH), 0);  // as a live participant holds it
  const auto result = clean_shared_memory(dir_.string());
  ::close(fd);
  EXPECT_TRUE(result.removed_files.empty());
  EXPECT_EQ(result.in_use, 1u);
  EXPECT_TRUE(fs::exists(dir_ / "fastrtps_fedcba9876543210"));
}

TEST_F(ShmClean, KeepsFreshFilesOfAStartingProcess) {
  make("fastrtps_00000000000000aa", false);
  make("fastrtps_00000000000000aa_el", false);
  EXPECT_TRUE(clean_shared_memory(dir_.string()).removed_files.empty());
}

TEST_F(ShmClean, RemovesDataSharingPoolsOfDeadWritersOnly) {
  const unsigned dead = dead_pid_bits();
  ASSERT_NE(dead, 0u);
  const fs::path gone = make(guid_name(dead));
  const fs::path mine = make(guid_name(static_cast<unsigned>(::getpid()) & 0xffff));
  const auto result = clean_shared_memory(dir_.string());
  EXPECT_FALSE(fs::exists(gone));
  EXPECT_TRUE(fs::exists(mine));
  EXPECT_EQ(result.in_use, 1u);
}

TEST_F(ShmClean, LeavesUnrelatedFilesAlone) {
  make("my_segment");
  make("fast_datasharing_garbage");
  EXPECT_TRUE(clean_shared_memory(dir_.string()).removed_files.empty());
  EXPECT_TRUE(fs::exists(dir_ / "my_segment"));
  EXPECT_TRUE(clean_shared_memory((dir_ / "missing").string()).removed_files.empty());
}
