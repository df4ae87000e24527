// Shared-memory hygiene for Fast DDS on one host. A process killed with SIGKILL leaves its SHM
// transport segments/ports (/dev/shm/fastrtps_*) and data-sharing pools
// (/dev/shm/fast_datasharing_*) behind; `fastdds shm clean` handles only the former.
//
//   ttvla::dds::clean_shared_memory();   // at the start of a test or a service
#pragma once

#include <cstddef>
#include <string>
#include <vector>

namespace ttvla::dds {

struct ShmCleanResult {
  size_t in_use = 0;                       // segments/ports/pools that belong to live processes
  std::vector<std::string> removed_files;  // what was deleted (full paths)
};

// Removes leftovers of dead processes only, so it is safe while other DDS processes run:
//  * fastrtps_<id> segments whose "_el" lock file no live process holds (the check `fastdds shm
//    clean` makes; locks younger than 2 s are left alone so that a starting process is never
//    raced), with their lock;
//  * fastrtps_port<N> ports that no listener holds the lock of, or that have no lock at all (their
//    last listener exited), with their lock: each while holding the port's own named mutex
//    (sem.fastrtps_port<N>_mutex), which Fast DDS holds whenever it opens or resets a port, so
//    no process opens the port between the check and the removal. The semaphore stays;
//  * fast_datasharing_<guid>_<entity> pools whose writer's process (the pid in the GUID prefix)
//    no longer exists.
// Never throws; files it cannot inspect are left alone.
ShmCleanResult clean_shared_memory(const std::string& directory = "/dev/shm");

}  // namespace ttvla::dds
