#include "server/net/subscription.h"

#include <algorithm>
#include <cmath>
#include <set>

#include "proto/convert.h"
#include "proto/framing.h"

namespace cvbar {

SubscriptionOptions SubscriptionOptions::FromProto(const v1::Subscribe& s) {
  SubscriptionOptions o;
  o.max_rate_hz = s.max_rate_hz();
  o.objects.assign(s.objects().begin(), s.objects().end());
  o.by_id = s.by_id();
  o.udp_port = s.udp_port();
  o.client_name = s.client_name();
  return o;
}

Status SubscriptionOptions::Check() const {
  if (!std::isfinite(max_rate_hz) || max_rate_hz < 0)
    return InvalidArgument("subscribe.max_rate_hz: must be finite and >= 0 (0: every frame), got " +
                           std::to_string(max_rate_hz));
  if (udp_port > 65535)
    return InvalidArgument("subscribe.udp_port: must be in [0, 65535], got " +
                           std::to_string(udp_port));
  if (objects.size() > kMaxSubscribeObjects)
    return InvalidArgument("subscribe.objects: " + std::to_string(objects.size()) +
                           " names, at most " + std::to_string(kMaxSubscribeObjects));
  for (size_t i = 0; i < objects.size(); ++i) {
    if (objects[i].empty()) return InvalidArgument("subscribe.objects: empty object name");
    if (objects[i].size() > kMaxObjectNameBytes)
      return InvalidArgument("subscribe.objects: name " + std::to_string(i) + " has " +
                             std::to_string(objects[i].size()) + " bytes, at most " +
                             std::to_string(kMaxObjectNameBytes));
  }
  if (client_name.size() > kMaxClientNameBytes)
    return InvalidArgument("subscribe.client_name: " + std::to_string(client_name.size()) +
                           " bytes, at most " + std::to_string(kMaxClientNameBytes));
  return OkStatus();
}

ObjectFilter::ObjectFilter(const SubscriptionOptions& options)
    : names_(options.objects.begin(), options.objects.end()), by_id_(options.by_id) {
  if (names_.empty() && !by_id_) return;
  // Sorted and deduplicated (the filter is a set); each name is
  // length-prefixed so that no two filters give the same key.
  key_ = by_id_ ? "id;" : "name;";
  for (const std::string& n : names_) key_ += std::to_string(n.size()) + ":" + n;
}

bool ObjectIds::Register(const std::vector<std::string>& names) {
  bool added = false;
  for (const std::string& n : names) {
    if (n.empty() || ids_.count(n)) continue;
    ids_.emplace(n, next_++);
    added = true;
  }
  if (added) ++version_;
  return added;
}

uint32_t ObjectIds::Find(const std::string& name) const {
  auto it = ids_.find(name);
  return it == ids_.end() ? 0 : it->second;
}

void BuildDescriptions(const ObjectIds& ids, const std::vector<ObjectInfo>& known,
                       v1::ObjectDescriptions* out) {
  out->Clear();
  out->set_version(ids.version());
  std::vector<std::pair<uint32_t, std::string>> by_id;
  for (const auto& [name, id] : ids.ids()) by_id.emplace_back(id, name);
  std::sort(by_id.begin(), by_id.end());
  for (const auto& [id, name] : by_id) {
    ObjectInfo info{name, "", 0, {}};
    for (const ObjectInfo& k : known)
      if (k.name == name) info = k;
    ToProto(info, id, out->add_objects());
  }
}

RateGate::RateGate(double max_rate_hz) {
  if (max_rate_hz > 0 && std::isfinite(max_rate_hz))
    period_ns_ = std::max<int64_t>(1, static_cast<int64_t>(std::llround(1e9 / max_rate_hz)));
}

bool RateGate::Admit(int64_t now_ns) {
  if (period_ns_ == 0) return true;
  if (now_ns < next_ns_) return false;
  // Strict spacing: never two frames closer than one period.
  next_ns_ = now_ns + period_ns_;
  return true;
}

void FilterFrame(const v1::PoseFrame& frame, const ObjectFilter& filter, const ObjectIds& ids,
                 v1::PoseFrame* out) {
  out->Clear();
  out->set_seq(frame.seq());
  out->set_t_capture_ns(frame.t_capture_ns());
  out->set_t_publish_ns(frame.t_publish_ns());
  out->set_t_receive_ns(frame.t_receive_ns());
  for (const v1::ObjectPose& o : frame.objects()) {
    if (!filter.Wants(o.name())) continue;
    v1::ObjectPose* p = out->add_objects();
    *p = o;
    if (filter.by_id()) {
      if (const uint32_t id = ids.Find(o.name()); id != 0) {
        p->set_id(id);
        p->clear_name();
      }
    }
  }
}

FrameEncodings::FrameEncodings(v1::PoseFrame frame, SharedBytes all, size_t max_bytes)
    : frame_(std::move(frame)), all_(std::move(all)), max_bytes_(max_bytes) {}

SharedBytes FrameEncodings::For(const ObjectFilter& filter, const ObjectIds& ids) {
  const std::string& key = filter.key();
  if (key.empty() && all_) return all_;
  auto it = cache_.find(key);
  if (it != cache_.end()) return it->second;
  v1::Message m;
  FilterFrame(frame_, filter, ids, m.mutable_pose_frame());
  SharedBytes bytes;
  if (m.ByteSizeLong() <= max_bytes_)
    bytes = std::make_shared<const std::string>(m.SerializeAsString());
  cache_.emplace(key, bytes);
  return bytes;
}

std::string StreamSeqTail(uint64_t stream_seq) {
  std::string inner;
  AppendVarint((5 << 3) | 0, &inner);  // PoseFrame.stream_seq, varint
  AppendVarint(stream_seq, &inner);
  std::string tail;
  AppendVarint((3 << 3) | 2, &tail);  // Message.pose_frame, length-delimited
  AppendVarint(inner.size(), &tail);
  return tail + inner;
}

std::string FrameWithTail(std::string_view payload, std::string_view tail) {
  std::string out;
  out.reserve(payload.size() + tail.size() + 10);
  AppendVarint(payload.size() + tail.size(), &out);
  out.append(payload);
  out.append(tail);
  return out;
}

}  // namespace cvbar
