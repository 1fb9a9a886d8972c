// Per-subscriber stream options of the pose service (Subscribe fields 2-5),
// as pure pieces the PoseServer composes on its io thread; no sockets here.
//
//   SubscriptionOptions  what a Subscribe asked for (rate, object filter,
//                        by_id, UDP port), checked against fixed limits
//   ObjectFilter         the object filter and by_id, prepared once when the
//                        Subscribe arrives (name set, encoding key): no
//                        per-frame work depends on how many names were asked
//   ObjectIds            name -> id (>= 1), stable for the server's run;
//                        version + 1 whenever a new name appears
//   RateGate             "at most max_rate_hz": admits a frame or says when
//                        the next one may go (the server keeps only the
//                        newest pending frame: latest wins)
//   FrameEncodings       one published frame, serialised once per distinct
//                        (object filter, by_id), shared by all subscribers
//                        that asked for the same
//   StreamSeqTail        the per-subscriber stream_seq, appended to a shared
//                        encoding without re-serialising it
//
// Cost per published frame: a rate-limited subscriber whose slot has not
// come costs one comparison (the server keeps the frame, not its encoding,
// and encodes when the slot comes); any other costs one lookup of its
// prepared key. A Subscribe may list at most kMaxSubscribeObjects names of at
// most kMaxObjectNameBytes each, so a key is at most ~34 KB.
//
// Why a tail works: protobuf merges repeated occurrences of a singular
// message field, so `payload + tail`, where the tail is a second
// Message.pose_frame holding only stream_seq, parses as the frame with
// stream_seq set. Copying a frame is cheap; serialising it per client is not.
#pragma once

#include <cstdint>
#include <map>
#include <memory>
#include <set>
#include <string>
#include <string_view>
#include <vector>

#include "proto/cvbar.pb.h"
#include "server/base/service_types.h"
#include "server/base/status.h"

namespace cvbar {

// Limits of one Subscribe (SubscriptionOptions::Check refuses more).
constexpr size_t kMaxSubscribeObjects = 256;  // names in subscribe.objects
constexpr size_t kMaxObjectNameBytes = 128;   // bytes of one name
constexpr size_t kMaxClientNameBytes = 128;   // bytes of subscribe.client_name

struct SubscriptionOptions {
  double max_rate_hz = 0;            // 0: every frame
  std::vector<std::string> objects;  // names; empty: all
  bool by_id = false;                // frames carry ObjectPose.id, no names
  uint32_t udp_port = 0;             // 0: frames over TCP
  std::string client_name;           // for logs only

  static SubscriptionOptions FromProto(const v1::Subscribe& s);
  // INVALID_ARGUMENT naming the field and, for a size, the limit
  // ("subscribe.objects: 200000 names, at most 256"); names are never echoed.
  Status Check() const;
};

// The object filter and by_id of checked options, prepared once: the
// deduplicated name set and the encoding key. Subscribers with equal keys
// receive byte-identical frames (before stream_seq); rate and UDP port do
// not change the key.
class ObjectFilter {
 public:
  ObjectFilter() = default;  // every object, by name: the key is empty
  explicit ObjectFilter(const SubscriptionOptions& options);
  bool Wants(const std::string& name) const { return names_.empty() || names_.count(name) > 0; }
  bool by_id() const { return by_id_; }
  // Empty: every object by name (the publisher's own encoding).
  const std::string& key() const { return key_; }

 private:
  std::set<std::string> names_;  // empty: all
  bool by_id_ = false;
  std::string key_;
};

class ObjectIds {
 public:
  // Gives the names not seen before the next ids; true (and version() + 1)
  // when any was new.
  bool Register(const std::vector<std::string>& names);
  uint32_t Find(const std::string& name) const;  // 0: unknown
  uint64_t version() const { return version_; }
  const std::map<std::string, uint32_t>& ids() const { return ids_; }

 private:
  std::map<std::string, uint32_t> ids_;
  uint32_t next_ = 1;
  uint64_t version_ = 0;
};

// Descriptions of every registered object, kind/dof/markers from `known`
// (PoseService::ListObjects) where the name matches, ordered by id.
void BuildDescriptions(const ObjectIds& ids, const std::vector<ObjectInfo>& known,
                       v1::ObjectDescriptions* out);

class RateGate {
 public:
  explicit RateGate(double max_rate_hz = 0);
  // True: a frame may go now (and takes this slot). False: hold it until
  // next_slot_ns(). Times: CLOCK_MONOTONIC ns.
  bool Admit(int64_t now_ns);
  int64_t next_slot_ns() const { return next_ns_; }
  bool limited() const { return period_ns_ > 0; }

 private:
  int64_t period_ns_ = 0;
  int64_t next_ns_ = 0;
};

using SharedBytes = std::shared_ptr<const std::string>;

class FrameEncodings {
 public:
  // `frame` is the published frame with names; `all` its full encoding as a
  // serialised Message (what a subscriber without options gets; may be null).
  FrameEncodings(v1::PoseFrame frame, SharedBytes all, size_t max_bytes);
  // The serialised Message (no length prefix) for this filter, built on the
  // first call per key; `ids` must already hold the frame's names when by_id.
  // Null when it would exceed max_bytes.
  SharedBytes For(const ObjectFilter& filter, const ObjectIds& ids);
  const v1::PoseFrame& frame() const { return frame_; }
  size_t encodings() const { return cache_.size(); }  // serialisations so far

 private:
  v1::PoseFrame frame_;
  SharedBytes all_;
  size_t max_bytes_;
  std::map<std::string, SharedBytes> cache_;
};

// The frame a subscriber with `filter` receives: filtered, ids for names
// when by_id (an object without an id keeps its name).
void FilterFrame(const v1::PoseFrame& frame, const ObjectFilter& filter, const ObjectIds& ids,
                 v1::PoseFrame* out);

// Bytes to append to a serialised Message{pose_frame} to set its stream_seq.
std::string StreamSeqTail(uint64_t stream_seq);
// A TCP frame: length varint of payload + tail, then both.
std::string FrameWithTail(std::string_view payload, std::string_view tail);

}  // namespace cvbar
