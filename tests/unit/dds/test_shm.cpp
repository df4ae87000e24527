// clean_shared_memory() on a scratch directory laid out like /dev/shm: leftovers of dead
// processes go, files of live (or just starting) processes stay.
#include <gtest/gtest.h>

#include <fcntl.h>
#include <semaphore.h>
#include <sys/mman.h>
#include <sys/file.h>
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <set>
#include <vector>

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

  // A port's named mutex as Fast DDS leaves it: an unlocked process-shared semaphore in a file.
  fs::path make_port_mutex(const std::string& port) {
    const fs::path path = dir_ / ("sem." + port + "_mutex");
    const int fd = ::open(path.c_str(), O_RDWR | O_CREAT, 0644);
    EXPECT_GE(fd, 0);
    EXPECT_EQ(::ftruncate(fd, sizeof(sem_t)), 0);
    void* map = ::mmap(nullptr, sizeof(sem_t), PROT_READ | PROT_WRITE, MAP_SHARED, fd, 0);
    EXPECT_NE(map, MAP_FAILED);
    EXPECT_EQ(::sem_init(static_cast<sem_t*>(map), 1, 1), 0);
    ::munmap(map, sizeof(sem_t));
    ::close(fd);
    fs::last_write_time(path, fs::file_time_type::clock::now() - std::chrono::hours(1));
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

TEST_F(ShmClean, RemovesUnlockedSegmentsAndPortsWithTheirLocksButKeepsThePortMutex) {
  make("fastrtps_0123456789abcdef");
  make("fastrtps_0123456789abcdef_el");
  make("fastrtps_port7777");
  make("fastrtps_port7777_el");
  const fs::path mutex = make_port_mutex("fastrtps_port7777");
  const auto result = clean_shared_memory(dir_.string());
  EXPECT_EQ(result.removed_files.size(), 4u);
  EXPECT_EQ(std::vector<fs::path>(fs::directory_iterator(dir_), {}), std::vector<fs::path>{mutex});
}

TEST_F(ShmClean, RemovesOrphanPortsLeftByAnExitedListener) {
  make("fastrtps_port26660");
  make_port_mutex("fastrtps_port26660");
  make("fastrtps_port26661", false);  // just created: its lock may follow
  make_port_mutex("fastrtps_port26661");
  const auto result = clean_shared_memory(dir_.string());
  EXPECT_EQ(result.removed_files, std::vector<std::string>{(dir_ / "fastrtps_port26660").string()});
  EXPECT_TRUE(fs::exists(dir_ / "fastrtps_port26661"));
}

// A process opening the port holds its mutex: the port may be gaining a listener this moment, so
// it stays, and so does a port without a usable mutex.
TEST_F(ShmClean, KeepsPortsWhoseMutexIsHeldOrMissing) {
  make("fastrtps_port7000");
  make("fastrtps_port7000_el");
  const fs::path mutex = make_port_mutex("fastrtps_port7000");
  make("fastrtps_port7001");
  make("sem.fastrtps_port7001_mutex");  // too short to be a semaphore
  make("fastrtps_port7002");             // no mutex at all
  const int fd = ::open(mutex.c_str(), O_RDWR);
  ASSERT_GE(fd, 0);
  auto* sem = static_cast<sem_t*>(::mmap(nullptr, sizeof(sem_t), PROT_READ | PROT_WRITE, MAP_SHARED, fd, 0));
  ASSERT_NE(sem, MAP_FAILED);
  ASSERT_EQ(::sem_wait(sem), 0);  // as Fast DDS does while it opens the port
  const auto held = clean_shared_memory(dir_.string());
  EXPECT_TRUE(held.removed_files.empty());
  EXPECT_EQ(held.in_use, 3u);
  ASSERT_EQ(::sem_post(sem), 0);
  EXPECT_EQ(clean_shared_memory(dir_.string()).removed_files.size(), 2u);  // port 7000 and its lock
  int value = -1;
  EXPECT_EQ(::sem_getvalue(sem, &value), 0);
  EXPECT_EQ(value, 1) << "the mutex is left as it was found";
  ::munmap(sem, sizeof(sem_t));
  ::close(fd);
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
