// SwapBarriers: the frame lock's swap barriers of one PoseServer (module
// server/net, target cvbar_net; not part of its public surface). Renderers of
// a lock group (a CAVE's walls, a passive stereo pair) each report "I have
// finished frame k" (Query.swap_barrier) and are answered together once every
// member has, so they present k at the same refresh (client/render/frame_lock.h).
//
// A group is named by its members (1..64 printable ASCII characters) and
// exists from its first report on. It holds at most one round: the frame
// being waited for, how many members it waits for, the earliest deadline of
// the reports in it and those reports (one per session; each session waits
// at one barrier at a time). A report of frame F:
//   - F at or before the group's newest released frame (released within the
//     last second), or before the frame of the round now waiting: answered at
//     once, arrived 0, complete false -- the member is late and skips ahead;
//   - F after the waiting round's frame: that round is released at once,
//     incomplete (someone moved on, it cannot complete), and F's round starts;
//   - else it joins the round (its `members` must be the round's).
// A round releases, answering all its reports in one pass with the same
// release_ns (the daemon's CLOCK_MONOTONIC then), when `members` distinct
// sessions have reported (complete) or at its deadline (incomplete): a member
// that falls behind never holds the others longer than that. A session that
// leaves (disconnects, fails) drops its report unanswered.
//
// Deadlines are on the daemon's CLOCK_MONOTONIC (the clock of ClockSync's
// replies, server/base/clock.h); the deadline timer is an asio steady_timer,
// whose clock on Linux is the same CLOCK_MONOTONIC. A deadline of 0 means
// 1 s from now; one already past by at most 1 s means now (a late member);
// anything further than 1 s either side is refused (not a time on the
// daemon's clock). State is bounded: at most kMaxBarrierGroups groups (an
// idle one, the least recently used, gives way to a new name), at most
// `members` <= kMaxBarrierMembers reports per group.
//
// Everything runs on the io thread; answers are called from Report (at once)
// or from a release, never while the table is being changed.
//
//   SwapBarriers barriers(io);
//   Status s = barriers.Report(session, request, [](const SwapBarrierResult& r) { ... });
//   barriers.Leave(session);  // in the session's Close
#pragma once

#include <cstddef>
#include <cstdint>
#include <functional>
#include <map>
#include <optional>
#include <string>
#include <utility>
#include <vector>

// After <utility>: Asio's awaitable.hpp uses std::exchange unincluded.
#include <boost/asio.hpp>

#include "server/base/service_types.h"
#include "server/base/status.h"

namespace cvbar::net_internal {

constexpr size_t kMaxBarrierGroups = 64;
constexpr uint32_t kMaxBarrierMembers = 64;
constexpr size_t kMaxBarrierGroupChars = 64;
constexpr int64_t kMaxBarrierWaitNs = 1'000'000'000;  // a report is held at most this long

// The deadline a report waits until, from its fields and the daemon's clock:
// INVALID_ARGUMENT naming the field ("swap_barrier.members: must be in
// [1, 64], got 0") for a group that is empty, longer than 64 characters or
// not printable ASCII, members outside [1, 64], or a deadline more than 1 s
// away from `now_ns` either side.
Result<int64_t> CheckSwapBarrier(const SwapBarrierRequest& request, int64_t now_ns);

class SwapBarriers {
 public:
  using Member = const void*;  // a session, only ever compared
  using Answer = std::function<void(const SwapBarrierResult&)>;

  explicit SwapBarriers(boost::asio::io_context& io) : io_(io) {}

  // A member's report. Refused (nothing held, `answer` never called): the
  // CheckSwapBarrier errors; FAILED_PRECONDITION when `member` already waits
  // at a barrier; INVALID_ARGUMENT when the round waiting for this frame
  // counts a different number of members; RESOURCE_EXHAUSTED when
  // kMaxBarrierGroups groups all have reports waiting. Otherwise OK, and
  // `answer` is called once: before Report returns, or at the release.
  Status Report(Member member, const SwapBarrierRequest& request, Answer answer);
  // Drops `member`'s waiting report, unanswered (no-op when it has none).
  void Leave(Member member);
  // The server stops: every report dropped unanswered, every timer cancelled.
  void Clear();

  size_t groups() const { return groups_.size(); }

 private:
  struct Waiter {
    Member member;
    Answer answer;
  };
  struct Group {
    explicit Group(boost::asio::io_context& io) : timer(io) {}
    std::optional<uint64_t> released;  // the newest released frame
    int64_t released_ns = 0;
    // The round waiting (waiting not empty).
    uint64_t frame = 0;
    uint32_t members = 0;
    int64_t deadline_ns = 0;
    std::vector<Waiter> waiting;
    boost::asio::steady_timer timer;
    int64_t used_ns = 0;  // last report (which idle group gives way)
  };
  using Groups = std::map<std::string, Group>;

  // The group named so, made (evicting an idle one when full) if need be;
  // null when all kMaxBarrierGroups have reports waiting.
  Group* Find(const std::string& name, int64_t now_ns);
  // Answers the waiting round and records its frame as released.
  void Release(Group* g, bool complete, int64_t now_ns);
  void ArmTimer(const std::string& name, Group* g);
  void OnTimer(const std::string& name);

  boost::asio::io_context& io_;
  Groups groups_;
  std::map<Member, std::string> waiting_in_;  // member -> the group it waits in
};

}  // namespace cvbar::net_internal
