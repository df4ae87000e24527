// The learner's join of observations, actions and progress into transitions (see transition_buffer.h).
#include "ttvla/learner/transition_buffer.h"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <stdexcept>

namespace ttvla::learner {

const char* verdict_name(Verdict v) {
  switch (v) {
    case Verdict::accepted: return "accepted";
    case Verdict::duplicate: return "duplicate";
    case Verdict::stale_step: return "stale_step";
    case Verdict::unknown_episode: return "unknown_episode";
    case Verdict::old_episode: return "old_episode";
    case Verdict::step_out_of_range: return "step_out_of_range";
    case Verdict::invalid_progress: return "invalid_progress";
    case Verdict::invalid_action: return "invalid_action";
  }
  return "?";
}

uint64_t TransitionBufferStats::rejected() const {
  uint64_t n = 0;
  for (size_t i = 0; i < kVerdictCount; ++i) {
    const auto v = static_cast<Verdict>(i);
    if (v != Verdict::accepted && v != Verdict::duplicate) n += verdicts[i];
  }
  return n;
}

TransitionBuffer::TransitionBuffer(TransitionBufferConfig config) : config_(config) {
  if (config_.batch_size == 0) throw std::invalid_argument("transition buffer: batch_size must be > 0");
  if (config_.capacity < config_.batch_size) {
    throw std::invalid_argument("transition buffer: capacity must be >= batch_size");
  }
  if (config_.history == 0) throw std::invalid_argument("transition buffer: history must be > 0");
  history_.assign(config_.history, Seen{});
}

void TransitionBuffer::clear_episode() {
  stats_.discarded_at_reset += records_.size() + ready_.size();
  records_.clear();
  joinable_.clear();
  ready_.clear();
  std::fill(history_.begin(), history_.end(), Seen{});
  frontier_ = 0;
  horizon_ = 0;
}

void TransitionBuffer::begin_episode(uint64_t episode_id, uint32_t horizon) {
  end_episode();
  // Beginning an id again (a restart) makes it current rather than old.
  old_episodes_.erase(std::remove(old_episodes_.begin(), old_episodes_.end(), episode_id), old_episodes_.end());
  episode_ = episode_id;
  horizon_ = horizon;
  ++stats_.episodes;
}

void TransitionBuffer::end_episode() {
  if (!episode_) return;
  clear_episode();
  old_episodes_.push_back(*episode_);
  while (old_episodes_.size() > config_.old_episodes) old_episodes_.pop_front();
  episode_.reset();
}

bool TransitionBuffer::is_old_episode(uint64_t episode_id) const {
  return std::find(old_episodes_.begin(), old_episodes_.end(), episode_id) != old_episodes_.end();
}

Verdict TransitionBuffer::finish(Verdict v) {
  ++stats_.verdicts[static_cast<size_t>(v)];
  return v;
}

Verdict TransitionBuffer::screen(uint64_t episode_id, uint32_t step, Part kind, uint32_t max_step) {
  if (!episode_ || episode_id != *episode_) {
    return is_old_episode(episode_id) ? Verdict::old_episode : Verdict::unknown_episode;
  }
  if (horizon_ > 0 && step > max_step) return Verdict::step_out_of_range;
  if (step < frontier_) {
    const Seen& seen = history_[step % history_.size()];
    return (seen.step == step && (seen.parts & kind)) ? Verdict::duplicate : Verdict::stale_step;
  }
  auto it = records_.find(step);
  if (it != records_.end() && (it->second.parts & kind)) return Verdict::duplicate;
  return Verdict::accepted;
}

const TransitionBuffer::Record* TransitionBuffer::held_record(uint64_t step) const {
  auto it = records_.find(step);
  return it == records_.end() ? nullptr : &it->second;
}

// Each add: episode and step first (so foreign data is counted as foreign whatever it holds),
// then the values, then duplicates.
Verdict TransitionBuffer::add(const ObservationPart& part) {
  const Verdict v = screen(part.episode_id, part.step, kObservation, horizon_);
  if (v == Verdict::duplicate) {
    const Record* r = held_record(part.step);
    if (r && r->observation != part.handle) ++stats_.conflicting_duplicates;
  }
  if (v != Verdict::accepted) return finish(v);
  Record& r = records_[part.step];
  r.parts |= kObservation;
  r.observation = part.handle;
  note_changed(part.step);
  return finish(v);
}

Verdict TransitionBuffer::add(const ActionPart& part) {
  const Verdict v = screen(part.episode_id, part.step, kAction, horizon_ > 0 ? horizon_ - 1 : 0);
  const bool valid = std::isfinite(part.logp) && part.logp <= 0.0 &&
                     (config_.action_dims == 0 || part.tokens.size() == config_.action_dims);
  if (!valid && (v == Verdict::accepted || v == Verdict::duplicate || v == Verdict::stale_step)) {
    return finish(Verdict::invalid_action);
  }
  if (v == Verdict::duplicate) {
    const Record* r = held_record(part.step);
    if (r && (r->tokens != part.tokens || r->logp != part.logp || r->adapter_version != part.adapter_version)) {
      ++stats_.conflicting_duplicates;
    }
  }
  if (v != Verdict::accepted) return finish(v);
  Record& r = records_[part.step];
  r.parts |= kAction;
  r.tokens = part.tokens;
  r.logp = part.logp;
  r.adapter_version = part.adapter_version;
  note_changed(part.step);
  return finish(v);
}

Verdict TransitionBuffer::add(const ProgressPart& part) {
  const Verdict v = screen(part.episode_id, part.step, kProgress, horizon_);
  const bool valid = std::isfinite(part.progress) && part.progress >= 0.0 && part.progress <= 1.0;
  if (!valid && (v == Verdict::accepted || v == Verdict::duplicate || v == Verdict::stale_step)) {
    return finish(Verdict::invalid_progress);
  }
  if (v == Verdict::duplicate) {
    const Record* r = held_record(part.step);
    if (r && r->progress != part.progress) ++stats_.conflicting_duplicates;
  }
  if (v != Verdict::accepted) return finish(v);
  Record& r = records_[part.step];
  r.parts |= kProgress;
  r.progress = part.progress;
  note_changed(part.step);
  return finish(v);
}

bool TransitionBuffer::joinable(uint64_t step) const {
  auto it = records_.find(step);
  if (it == records_.end() || it->second.parts != kAll) return false;
  auto next = records_.find(step + 1);
  return next != records_.end() && (next->second.parts & kProgress);
}

void TransitionBuffer::note_changed(uint64_t step) {
  // A part at `step` can complete transition `step`, and (progress) transition `step - 1`.
  if (joinable(step)) joinable_.insert(step);
  if (step > frontier_ && joinable(step - 1)) joinable_.insert(step - 1);
  advance();
  enforce_capacity();
}

void TransitionBuffer::retire(uint64_t step) {
  auto it = records_.find(step);
  Seen& seen = history_[step % history_.size()];
  seen.step = step;
  seen.parts = it == records_.end() ? 0 : it->second.parts;
  if (it != records_.end()) records_.erase(it);
  joinable_.erase(step);
}

void TransitionBuffer::retire_below(uint64_t end) {
  // Steps without a record need no history entry: a lookup that finds another step's tag says stale.
  while (!records_.empty() && records_.begin()->first < end) retire(records_.begin()->first);
}

void TransitionBuffer::advance() {
  for (;;) {
    if (!joinable_.empty() && *joinable_.begin() == frontier_) {
      const Record& r = records_.at(frontier_);
      const Record& next = records_.at(frontier_ + 1);
      Transition t;
      t.episode_id = *episode_;
      t.step = static_cast<uint32_t>(frontier_);
      t.observation = r.observation;
      t.tokens = r.tokens;
      t.logp_old = r.logp;
      t.adapter_version = r.adapter_version;
      t.progress = r.progress;
      t.next_progress = next.progress;
      t.reward = next.progress - r.progress;
      ready_.push_back(std::move(t));
      ++stats_.transitions_joined;
      retire(frontier_);
      ++frontier_;
      continue;
    }
    if (config_.max_lag > 0 && !joinable_.empty() && *joinable_.rbegin() >= frontier_ + config_.max_lag) {
      // Give up the missing transition at the frontier, and the record-less steps after it that
      // are also max_lag behind the newest ready one, in one go.
      assert(!records_.empty());
      const uint64_t newest = *joinable_.rbegin();
      uint64_t next = frontier_ + 1;
      if (records_.begin()->first > frontier_) {
        next = std::min(records_.begin()->first, newest - config_.max_lag + 1);
      }
      retire_below(next);
      stats_.gaps += next - frontier_;
      frontier_ = next;
      continue;
    }
    break;
  }
}

void TransitionBuffer::enforce_capacity() {
  while (held() > config_.capacity) {
    ++stats_.dropped_capacity;
    if (!ready_.empty()) {
      ready_.pop_front();
      continue;
    }
    // The oldest record goes, and with it every transition up to its step.
    assert(!records_.empty());
    const uint64_t oldest = records_.begin()->first;
    stats_.gaps += oldest - frontier_;
    retire_below(oldest + 1);
    frontier_ = oldest + 1;
    advance();
  }
}

bool TransitionBuffer::pop_batch(std::vector<Transition>& out) {
  if (ready_.size() < config_.batch_size) return false;
  out.clear();
  for (size_t i = 0; i < config_.batch_size; ++i) {
    out.push_back(std::move(ready_.front()));
    ready_.pop_front();
  }
  stats_.transitions_emitted += out.size();
  return true;
}

size_t TransitionBuffer::pop_all(std::vector<Transition>& out) {
  out.assign(std::make_move_iterator(ready_.begin()), std::make_move_iterator(ready_.end()));
  ready_.clear();
  stats_.transitions_emitted += out.size();
  return out.size();
}

}  // namespace ttvla::learner
