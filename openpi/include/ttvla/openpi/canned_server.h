// A policy server that speaks the openpi protocol and answers every request with one fixed reply
// at once: the round trip of a server with no model time, for `ttvla bench bridge` and tests.
#pragma once

#include <cstdint>
#include <memory>
#include <vector>

namespace ttvla::openpi {

class CannedServer {
 public:
  // Listens on 127.0.0.1, a free port; sends `metadata` to each client, then `reply` per request.
  CannedServer(std::vector<uint8_t> metadata, std::vector<uint8_t> reply);
  ~CannedServer();
  CannedServer(const CannedServer&) = delete;
  CannedServer& operator=(const CannedServer&) = delete;
  uint16_t port() const;
  uint64_t requests() const;  // requests answered so far

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace ttvla::openpi
