// diff_recordings: two recordings compared message by message in their JSON form (record.h),
// field by field, with the normalisations that make two runs of the same seeds comparable.
#include "ttvla/record/record.h"

#include <algorithm>
#include <cmath>
#include <set>

namespace ttvla::record {

namespace {

// Appends "path: a -> b" for each leaf where `a` and `b` differ beyond `tolerance`.
void compare(const nlohmann::json& a, const nlohmann::json& b, double tolerance, const std::string& path,
             std::vector<std::string>& out) {
  if (a.is_number() && b.is_number() && !(a.is_number_integer() && b.is_number_integer())) {
    const double x = a.get<double>(), y = b.get<double>();
    if (x == y || std::abs(x - y) <= tolerance * std::max({1.0, std::abs(x), std::abs(y)})) return;
  } else if (a.type() == b.type() && (a.is_object() || a.is_array())) {
    if (a.is_array() && a.size() == b.size()) {
      for (size_t i = 0; i < a.size(); ++i) compare(a[i], b[i], tolerance, path + "/" + std::to_string(i), out);
      return;
    }
    if (a.is_object()) {
      std::set<std::string> keys;
      for (const auto& [k, v] : a.items()) keys.insert(k);
      for (const auto& [k, v] : b.items()) keys.insert(k);
      for (const auto& k : keys) {
        if (a.contains(k) && b.contains(k)) {
          compare(a[k], b[k], tolerance, path + "/" + k, out);
        } else {
          out.push_back(path + "/" + k + ": " + (a.contains(k) ? a[k].dump() : "(none)") + " -> " +
                        (b.contains(k) ? b[k].dump() : "(none)"));
        }
      }
      return;
    }
  } else if (a == b) {
    return;
  }
  out.push_back((path.empty() ? "/" : path) + ": " + a.dump() + " -> " + b.dump());
}

void erase_fields(nlohmann::json& j, const std::vector<std::string>& names) {
  if (j.is_object())
    for (const auto& name : names) j.erase(name);
  if (j.is_object() || j.is_array())
    for (auto& child : j) erase_fields(child, names);
}

std::map<std::string, std::vector<nlohmann::json>> load(const std::string& file, const DiffOptions& options) {
  mcap::Reader reader(file);
  const std::vector<dds::TopicSpec> selected = select_topics(options.topics);
  std::map<uint64_t, uint64_t> episode_ordinal;
  std::map<std::string, std::vector<nlohmann::json>> by_topic;
  mcap::MessageView m;
  while (reader.next(m)) {
    const auto channel = reader.channels().find(m.channel_id);
    if (channel == reader.channels().end()) continue;  // a message of an undeclared channel
    const std::string& topic = channel->second.topic;
    const auto spec = std::find_if(selected.begin(), selected.end(), [&](const auto& s) { return s.topic == topic; });
    if (spec == selected.end()) continue;  // the camera view (same pixels as the observation), unselected
    nlohmann::json j = to_json(*spec, m.data, m.size);
    erase_fields(j, options.ignore_fields);
    if (options.renumber_episodes && j.contains("episode_id")) {
      const uint64_t id = j["episode_id"].get<uint64_t>();
      j["episode_id"] = episode_ordinal.emplace(id, episode_ordinal.size()).first->second;
      j.erase("checksum");
    }
    by_topic[topic].push_back(std::move(j));
  }
  return by_topic;
}

}  // namespace

std::vector<TopicDiff> diff_recordings(const std::string& a, const std::string& b, const DiffOptions& options) {
  const auto left = load(a, options), right = load(b, options);
  std::set<std::string> topics;
  for (const auto& [t, v] : left) topics.insert(t);
  for (const auto& [t, v] : right) topics.insert(t);
  std::vector<TopicDiff> out;
  static const std::vector<nlohmann::json> kNone;
  for (const auto& topic : topics) {
    const auto& l = left.count(topic) ? left.at(topic) : kNone;
    const auto& r = right.count(topic) ? right.at(topic) : kNone;
    TopicDiff d{topic, l.size(), r.size()};
    for (size_t i = 0; i < std::min(l.size(), r.size()); ++i) {
      std::vector<std::string> fields;
      compare(l[i], r[i], options.float_tolerance, "", fields);
      if (fields.empty()) continue;
      if (d.differing++ < options.max_shown)
        for (const auto& f : fields) d.shown.push_back("#" + std::to_string(i) + " " + f);
    }
    out.push_back(std::move(d));
  }
  return out;
}

}  // namespace ttvla::record
