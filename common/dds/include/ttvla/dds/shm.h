// Shared-memory hygiene for Fast DDS on one host. A process killed with SIGKILL leaves its SHM
// transport segment (/dev/shm/fastrtps_<id>, 16 MiB with our profiles) and data-sharing pools
// (/dev/shm/fast_datasharing_*) behind; `fastdds shm clean` handles only the former.
//
//   ttvla::dds::clean_shared_memory();   // at the start of a test or a service
#pragma once

#include <cstddef>
#include <string>
#include <vector>

namespace ttvla::dds {

struct ShmCleanResult {
  size_t in_use = 0;                       // segments and pools that belong to live processes
  std::vector<std::string> removed_files;  // what was deleted (full paths)
};

// Removes leftovers of dead processes only, so it is safe while other DDS processes run:
//  * fastrtps_<id> segments whose "_el" lock file no live process holds (the check `fastdds shm
//    clean` makes; locks younger than 2 s are left alone so that a starting process is never
//    raced), with their lock;
//  * fast_datasharing_<guid>_<entity> pools whose writer's process (the pid in the GUID prefix)
//    no longer exists.
// Ports (fastrtps_port<N>, 62 KB each, one per domain and participant id) are never removed,
// even when no listener holds them: a live participant keeps every port it has sent to mapped,
// so a port removed after its listener exited leaves that participant writing into a file
// nobody reads once a new participant takes the id (seen: a participant started after such a
// removal discovered none of a live peer's endpoints; started without it, all of them). Fast DDS
// resets a dead listener's port itself, safely, when the next listener opens it.
// Never throws; files it cannot inspect are left alone.
ShmCleanResult clean_shared_memory(const std::string& directory = "/dev/shm");

}  // namespace ttvla::dds
