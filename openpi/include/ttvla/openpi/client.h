// A client of one openpi policy server (websocket, binary frames, strict request/reply): the
// server sends its metadata first, then one reply per request; an error is a text frame with the
// server's traceback followed by a close. Every failure throws ServerError with a reason a
// person can act on, and drops the connection: a late reply must never pair with the next
// request. connect() again to go on.
#pragma once

#include <chrono>
#include <cstdint>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

namespace ttvla::openpi {

class ServerError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

class PolicyClient {
 public:
  struct Options {
    std::string uri;  // ws://HOST:PORT
    std::chrono::milliseconds connect_timeout{5000};
    std::chrono::milliseconds call_timeout{5000};
  };
  explicit PolicyClient(Options options);
  ~PolicyClient();
  PolicyClient(const PolicyClient&) = delete;
  PolicyClient& operator=(const PolicyClient&) = delete;

  // Opens the connection and reads the metadata frame (kept in metadata()). Throws ServerError.
  void connect();
  bool connected() const;
  void disconnect();
  // Sends `request` (one binary frame) and returns the reply's bytes. Throws ServerError (the
  // server's text, its close, the timeout) and then is disconnected.
  const std::vector<uint8_t>& call(const std::vector<uint8_t>& request);
  const std::vector<uint8_t>& metadata() const;
  const Options& options() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace ttvla::openpi
