// PoseClient's request calls: one Query, its Reply matched by request id
// (Call), the typed queries over it, and the clock sync exchanges (a burst on
// connect, one more every clock_sync_interval_ms) with the clock they feed.
#include <algorithm>

#include "client/pose/pose_client_impl.h"
#include "proto/convert.h"

namespace cvbar {

// Sends a Query and waits for its Reply (one retry after a reconnect with
// auto_reconnect). A Reply carrying an Error becomes that Status.
Result<v1::Reply> PoseClient::Impl::Call(v1::Query query, const char* what, int timeout_ms) {
  if (timeout_ms < 0) timeout_ms = options.query_timeout_ms;
  Status last;
  for (int attempt = 0; attempt < 2; ++attempt) {
    last = Ensure();
    if (!last.ok()) {
      if (Retryable(last, attempt)) continue;
      return last;
    }
    const Clock::time_point deadline = DeadlineAfter(timeout_ms);
    query.set_request_id(next_request_id++);
    pending_id = query.request_id();
    reply.reset();
    v1::Message m;
    *m.mutable_query() = query;
    last = Send(m, deadline);
    if (last.ok()) last = WaitFor([&] { return reply.has_value(); }, deadline);
    pending_id = 0;
    if (last.ok()) {
      v1::Reply r = std::move(*reply);
      reply.reset();
      if (r.result_case() == v1::Reply::kError) return FromProto(r.error());
      return r;
    }
    if (last.code() == StatusCode::kDeadlineExceeded)
      return Status(StatusCode::kDeadlineExceeded, std::string(what) + ": no reply from " + where +
                                                       " within " + std::to_string(timeout_ms) +
                                                       " ms");
    if (!Retryable(last, attempt)) return last;
  }
  return last;
}

Status PoseClient::Impl::WrongKind(const char* what, const v1::Reply& r) {
  return Internal(std::string(what) + ": server replied with result kind " +
                  std::to_string(static_cast<int>(r.result_case())));
}

Status PoseClient::Impl::SendClockSync(uint64_t* id) {
  v1::Message m;
  *id = next_request_id++;
  m.mutable_query()->set_request_id(*id);
  const int64_t t0 = Now();
  m.mutable_query()->mutable_clock_sync()->set_client_send_ns(t0);
  clock_pending[*id] = t0;
  return Send(m, DeadlineAfter(options.query_timeout_ms));
}

// Blocking exchanges, one after the other.
Status PoseClient::Impl::SyncClock(int exchanges) {
  for (int i = 0; i < exchanges && !clock_unsupported; ++i) {
    uint64_t id = 0;
    CVBAR_RETURN_IF_ERROR(SendClockSync(&id));
    Status s = WaitFor([&] { return clock_pending.count(id) == 0; },
                       DeadlineAfter(options.query_timeout_ms));
    if (!s.ok()) {
      clock_pending.erase(id);
      return s;
    }
  }
  if (clock_unsupported) return Unimplemented("server " + where + " does not answer ClockSync");
  return OkStatus();
}

// The periodic exchange: sent now, answered whenever a later read sees it.
void PoseClient::Impl::MaybeSyncClock() {
  if (!connected || clock_unsupported || options.clock_sync_interval_ms <= 0) return;
  if (info.auth_required && role.empty()) return;  // not yet authenticated: it would be refused
  if (Clock::now() < next_clock_sync) return;
  next_clock_sync = DeadlineAfter(options.clock_sync_interval_ms);
  if (clock_pending.size() > 4) clock_pending.clear();  // unanswered: forget them
  uint64_t id = 0;
  (void)SendClockSync(&id);  // a failed send marks the connection lost
}

// A Reply to one of our ClockSyncs: one sample (t3 = now).
void PoseClient::Impl::OnClockReply(const v1::Reply& r, int64_t t0) {
  if (r.result_case() != v1::Reply::kClock) {
    clock_unsupported = true;
    return;
  }
  const int64_t t3 = Now();
  const v1::ClockSyncResult& c = r.clock();
  if (c.client_send_ns() != t0) return;  // not our stamp: ignore
  (void)sync.Add({t0, c.server_receive_ns(), c.server_send_ns(), t3});
}

Result<ObjectPose> PoseClient::GetPose(const std::string& name, std::optional<int64_t> at_ns) {
  v1::Query q;
  q.mutable_get_pose()->set_name(name);
  if (at_ns) q.mutable_get_pose()->set_at_ns(*at_ns);
  CVBAR_ASSIGN_OR_RETURN(v1::Reply r, impl_->Call(std::move(q), "GetPose"));
  if (r.result_case() != v1::Reply::kPose) return Impl::WrongKind("GetPose", r);
  return FromProto(r.pose());
}

Result<ObjectPose> PoseClient::GetPoseAtClientTime(const std::string& name, int64_t client_ns) {
  if (!impl_->sync.Estimate(client_ns).valid())
    return FailedPrecondition("GetPoseAtClientTime: no clock estimate for " + impl_->where +
                              " yet (connect first; the server must answer ClockSync)");
  return GetPose(name, ToDaemonTime(client_ns));
}

ClockEstimate PoseClient::clock() const { return impl_->sync.Estimate(impl_->Now()); }

Status PoseClient::SyncClock(int exchanges) {
  CVBAR_RETURN_IF_ERROR(impl_->Ensure());
  return impl_->SyncClock(exchanges);
}

int64_t PoseClient::ToDaemonTime(int64_t client_ns) const {
  return client_ns + impl_->sync.Estimate(client_ns).offset_ns;
}

int64_t PoseClient::ToClientTime(int64_t daemon_ns) const {
  return daemon_ns - impl_->sync.Estimate(impl_->Now()).offset_ns;
}

int64_t PoseClient::NowNs() const { return impl_->Now(); }

Result<std::vector<ObjectInfo>> PoseClient::ListObjects() {
  v1::Query q;
  q.mutable_list_objects();
  CVBAR_ASSIGN_OR_RETURN(v1::Reply r, impl_->Call(std::move(q), "ListObjects"));
  if (r.result_case() != v1::Reply::kObjects) return Impl::WrongKind("ListObjects", r);
  return FromProto(r.objects());
}

Result<Stats> PoseClient::GetStats() {
  v1::Query q;
  q.mutable_get_stats();
  CVBAR_ASSIGN_OR_RETURN(v1::Reply r, impl_->Call(std::move(q), "GetStats"));
  if (r.result_case() != v1::Reply::kStats) return Impl::WrongKind("GetStats", r);
  return FromProto(r.stats());
}

Result<WorldSnapshot> PoseClient::GetWorld() {
  v1::Query q;
  q.mutable_get_world();
  CVBAR_ASSIGN_OR_RETURN(v1::Reply r, impl_->Call(std::move(q), "GetWorld"));
  if (r.result_case() != v1::Reply::kWorld) return Impl::WrongKind("GetWorld", r);
  return FromProto(r.world());
}

Result<TeachResult> PoseClient::Teach(const TeachRequest& request) {
  v1::Query q;
  ToProto(request, q.mutable_teach());
  CVBAR_ASSIGN_OR_RETURN(v1::Reply r, impl_->Call(std::move(q), "Teach"));
  if (r.result_case() != v1::Reply::kTeach) return Impl::WrongKind("Teach", r);
  return FromProto(r.teach());
}

Result<Parameter> PoseClient::SetParameter(const std::string& key, const std::string& value) {
  v1::Query q;
  q.mutable_set_parameter()->set_key(key);
  q.mutable_set_parameter()->set_value(value);
  CVBAR_ASSIGN_OR_RETURN(v1::Reply r, impl_->Call(std::move(q), "SetParameter"));
  if (r.result_case() != v1::Reply::kParameter) return Impl::WrongKind("SetParameter", r);
  return FromProto(r.parameter());
}

Result<std::vector<Parameter>> PoseClient::ListParameters() {
  v1::Query q;
  q.mutable_list_parameters();
  CVBAR_ASSIGN_OR_RETURN(v1::Reply r, impl_->Call(std::move(q), "ListParameters"));
  if (r.result_case() != v1::Reply::kParameters) return Impl::WrongKind("ListParameters", r);
  return FromProto(r.parameters());
}

Result<SwapBarrierResult> PoseClient::SwapBarrier(const SwapBarrierRequest& request) {
  // The daemon holds the reply until the release, at most 1 s and never past
  // the deadline (server/net/swap_barrier.h): wait that long, plus a query's
  // time. Without a clock estimate the hold is taken as the full second.
  constexpr int64_t kMaxHoldNs = 1'000'000'000;
  int64_t hold_ns = kMaxHoldNs;
  const int64_t now = impl_->Now();
  if (request.deadline_ns != 0 && impl_->sync.Estimate(now).valid())
    hold_ns = std::clamp(request.deadline_ns - ToDaemonTime(now), int64_t{0}, kMaxHoldNs);
  v1::Query q;
  ToProto(request, q.mutable_swap_barrier());
  const int timeout_ms =
      static_cast<int>(hold_ns / 1'000'000) + 1 + impl_->options.query_timeout_ms;
  CVBAR_ASSIGN_OR_RETURN(v1::Reply r, impl_->Call(std::move(q), "SwapBarrier", timeout_ms));
  if (r.result_case() != v1::Reply::kSwapBarrier) return Impl::WrongKind("SwapBarrier", r);
  return FromProto(r.swap_barrier());
}

}  // namespace cvbar
