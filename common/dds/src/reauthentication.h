// The watch over peers that a secured participant dropped at the end of their lease and that came
// back. Fast DDS 2.9.1 cannot authenticate such a pair again when the lease ended on this side
// only: the other side still holds the old session, discards the new handshake request (or, as
// the handshake's responder, never starts one), and nothing ever matches again
// (docs/RELIABILITY.md, "A secured pair after a lease ended on one side"). Only a new participant
// (a new GUID) is met afresh, so a peer back for `timeout` without being authorized makes the
// participant ask its process to exit, for its supervisor to start it again.
#pragma once

#include <chrono>
#include <map>
#include <optional>

#include "ttvla/dds/participant.h"

namespace ttvla::dds {

// The state alone (no threads, no DDS), fed by the participant's discovery and authentication
// callbacks; not thread-safe.
class ReauthenticationWatch {
 public:
  using Clock = std::chrono::steady_clock;
  explicit ReauthenticationWatch(Clock::duration timeout) : timeout_(timeout) {}

  void dropped(const GuidPrefix& peer) { peers_[peer] = std::nullopt; }  // its lease ended here
  void discovered(const GuidPrefix& peer, Clock::time_point now) {
    if (auto it = peers_.find(peer); it != peers_.end() && !it->second) it->second = now;
  }
  void removed(const GuidPrefix& peer) { peers_.erase(peer); }     // it left in order
  void authorized(const GuidPrefix& peer) { peers_.erase(peer); }  // the handshake completed

  // A dropped peer back for `timeout` or longer and still not authorized.
  std::optional<GuidPrefix> stuck(Clock::time_point now) const {
    for (const auto& [peer, back_at] : peers_)
      if (back_at && now - *back_at >= timeout_) return peer;
    return std::nullopt;
  }
  bool watching() const { return !peers_.empty(); }

 private:
  Clock::duration timeout_;
  std::map<GuidPrefix, std::optional<Clock::time_point>> peers_;  // peer -> when it came back
};

}  // namespace ttvla::dds
