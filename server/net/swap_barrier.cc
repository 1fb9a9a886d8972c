// SwapBarriers (server/net/swap_barrier.h): the checks of a report, the
// rounds of each lock group, their release and their deadline timers.
#include "server/net/swap_barrier.h"

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <string>

#include "server/base/clock.h"
#include "server/base/log.h"

namespace cvbar::net_internal {
namespace {

std::string SecondsText(int64_t ns) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.3f s", static_cast<double>(ns) * 1e-9);
  return buf;
}

}  // namespace

Result<int64_t> CheckSwapBarrier(const SwapBarrierRequest& r, int64_t now_ns) {
  const bool printable = std::all_of(r.group.begin(), r.group.end(), [](char c) {
    return static_cast<unsigned char>(c) >= 0x20 && static_cast<unsigned char>(c) <= 0x7e;
  });
  if (r.group.empty() || r.group.size() > kMaxBarrierGroupChars || !printable)
    return InvalidArgument("swap_barrier.group: must be 1.." +
                           std::to_string(kMaxBarrierGroupChars) +
                           " printable ASCII characters, got " + std::to_string(r.group.size()) +
                           " bytes" + (printable ? "" : " with unprintable ones"));
  if (r.members < 1 || r.members > kMaxBarrierMembers)
    return InvalidArgument("swap_barrier.members: must be in [1, " +
                           std::to_string(kMaxBarrierMembers) + "], got " +
                           std::to_string(r.members));
  if (r.deadline_ns == 0) return now_ns + kMaxBarrierWaitNs;
  // now_ns is CLOCK_MONOTONIC (>= 0, far below 2^62): neither bound overflows.
  if (r.deadline_ns > now_ns + kMaxBarrierWaitNs || r.deadline_ns < now_ns - kMaxBarrierWaitNs)
    return InvalidArgument(
        "swap_barrier.deadline_ns: must be within 1 s of the daemon's CLOCK_MONOTONIC (now " +
        std::to_string(now_ns) + " ns), got " +
        (r.deadline_ns > now_ns ? SecondsText(r.deadline_ns - now_ns) + " ahead"
                                : "more than 1 s ago"));
  return std::max(r.deadline_ns, now_ns);
}

Status SwapBarriers::Report(Member member, const SwapBarrierRequest& r, Answer answer) {
  const int64_t now = MonotonicNowNs();
  CVBAR_ASSIGN_OR_RETURN(const int64_t deadline, CheckSwapBarrier(r, now));
  if (auto it = waiting_in_.find(member); it != waiting_in_.end())
    return FailedPrecondition("swap_barrier: this session already waits at a barrier (group '" +
                              it->second + "'); one at a time");
  Group* g = Find(r.group, now);
  if (!g)
    return ResourceExhausted("swap_barrier.group: " + std::to_string(kMaxBarrierGroups) +
                             " groups have reports waiting, the most a server holds");
  if (g->released && now - g->released_ns > kMaxBarrierWaitNs) g->released.reset();  // stale
  const bool late =
      (g->released && r.frame <= *g->released) || (!g->waiting.empty() && r.frame < g->frame);
  if (late) {
    g->used_ns = now;
    answer({r.frame, 0, false, now});
    return OkStatus();
  }
  if (!g->waiting.empty() && r.frame == g->frame && r.members != g->members)
    return InvalidArgument("swap_barrier.members: group '" + r.group + "' waits for " +
                           std::to_string(g->members) + " members at frame " +
                           std::to_string(g->frame) + ", this report says " +
                           std::to_string(r.members));
  g->used_ns = now;
  if (!g->waiting.empty() && r.frame > g->frame) Release(g, false, now);  // a member moved on
  if (g->waiting.empty()) {
    g->frame = r.frame;
    g->members = r.members;
    g->deadline_ns = deadline;
  }
  g->waiting.push_back({member, std::move(answer)});
  waiting_in_[member] = r.group;
  if (g->waiting.size() >= g->members) {
    Release(g, true, now);
    return OkStatus();
  }
  if (g->waiting.size() == 1 || deadline < g->deadline_ns) {
    g->deadline_ns = std::min(g->deadline_ns, deadline);
    ArmTimer(r.group, g);
  }
  return OkStatus();
}

void SwapBarriers::Leave(Member member) {
  auto it = waiting_in_.find(member);
  if (it == waiting_in_.end()) return;
  auto g = groups_.find(it->second);
  waiting_in_.erase(it);
  if (g == groups_.end()) return;
  std::vector<Waiter>& w = g->second.waiting;
  w.erase(std::remove_if(w.begin(), w.end(), [&](const Waiter& x) { return x.member == member; }),
          w.end());
  if (w.empty()) g->second.timer.cancel();
}

void SwapBarriers::Clear() {
  for (auto& [name, g] : groups_) g.timer.cancel();
  groups_.clear();
  waiting_in_.clear();
}

SwapBarriers::Group* SwapBarriers::Find(const std::string& name, int64_t now_ns) {
  if (auto it = groups_.find(name); it != groups_.end()) return &it->second;
  if (groups_.size() >= kMaxBarrierGroups) {
    auto idle = groups_.end();
    for (auto it = groups_.begin(); it != groups_.end(); ++it)
      if (it->second.waiting.empty() &&
          (idle == groups_.end() || it->second.used_ns < idle->second.used_ns))
        idle = it;
    if (idle == groups_.end()) return nullptr;
    groups_.erase(idle);
  }
  Group& g = groups_.try_emplace(name, io_).first->second;
  g.used_ns = now_ns;
  return &g;
}

void SwapBarriers::Release(Group* g, bool complete, int64_t now_ns) {
  std::vector<Waiter> waiting = std::move(g->waiting);
  g->waiting.clear();
  g->timer.cancel();
  g->released = g->frame;
  g->released_ns = now_ns;
  for (const Waiter& w : waiting) waiting_in_.erase(w.member);
  const SwapBarrierResult result{g->frame, static_cast<uint32_t>(waiting.size()), complete, now_ns};
  if (!complete)
    CVBAR_LOG(kDebug, "net", "swap barrier: frame %llu released with %zu of %u members",
              static_cast<unsigned long long>(g->frame), waiting.size(), g->members);
  // The table is consistent before any answer runs (an answer may lead to
  // the next report of the same session).
  for (const Waiter& w : waiting) w.answer(result);
}

void SwapBarriers::ArmTimer(const std::string& name, Group* g) {
  g->timer.expires_at(
      std::chrono::steady_clock::time_point(std::chrono::nanoseconds(g->deadline_ns)));
  g->timer.async_wait([this, name](const boost::system::error_code& ec) {
    if (!ec) OnTimer(name);
  });
}

void SwapBarriers::OnTimer(const std::string& name) {
  auto it = groups_.find(name);
  if (it == groups_.end()) return;
  Group& g = it->second;
  const int64_t now = MonotonicNowNs();
  // A wait that completed just before a re-arm or a release runs anyway:
  // only a round whose deadline has come is released.
  if (g.waiting.empty() || g.deadline_ns > now) return;
  Release(&g, false, now);
}

}  // namespace cvbar::net_internal
