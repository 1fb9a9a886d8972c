// PoseSession (server/net/session.h): what a client sends -- Subscribe and
// Query dispatch to the PoseService, access control (Authenticate, roles;
// server/net/access.h) and Teach, whose answer comes back later through the
// ReplyChannel, and the frame lock's swap barrier (server/net/swap_barrier.h),
// whose answer waits for the other members of the group.
#include <atomic>
#include <exception>
#include <memory>
#include <optional>
#include <string>
#include <utility>

#include "proto/convert.h"
#include "proto/framing.h"
#include "server/base/clock.h"
#include "server/base/log.h"
#include "server/net/access.h"
#include "server/net/session.h"

namespace cvbar::net_internal {

void PoseSession::Handle(const v1::Message& msg) {
  if (msg.body_case() == v1::Message::kSubscribe && role_ == Role::kNone) {
    Fail(Status(StatusCode::kUnauthenticated,
                "subscribe: authenticate first (the server requires a token)"));
    return;
  }
  switch (msg.body_case()) {
    case v1::Message::kSubscribe:
      if (!ApplySubscription(msg.subscribe())) break;
      hello_deadline_.reset();  // the watchdog finds nothing due
      if (!subscribed_) {
        subscribed_ = true;
        ++core_->subscribers;
      }
      client_name_ = LogEscape(sub_.client_name);
      if (MayLog())
        CVBAR_LOG(kInfo, "net", "client %s%s subscribed", peer_.c_str(), NameSuffix().c_str());
      if (core_->last_world) EnqueueWorld(core_->last_world);
      if (sub_.by_id) SendDescriptionsOnSubscribe();
      break;
    case v1::Message::kQuery:
      Answer(msg.query());
      break;
    case v1::Message::kError:
      Close("client sent error: " + LogEscape(FromProto(msg.error()).ToString(), 200));
      break;
    default:
      // Unknown bodies (from a newer peer) and server-to-client messages
      // are ignored: only Queries require an answer.
      CVBAR_LOG(kDebug, "net", "client %s: ignoring message body %d", peer_.c_str(),
                static_cast<int>(msg.body_case()));
      break;
  }
}

void PoseSession::Answer(const v1::Query& q) {
  if (AnswerAccess(q)) return;  // Authenticate, or refused for this session's role
  if (q.kind_case() != v1::Query::KIND_NOT_SET) hello_deadline_.reset();
  v1::Message m;
  v1::Reply* reply = m.mutable_reply();
  reply->set_request_id(q.request_id());
  const int64_t received_ns = MonotonicNowNs();  // ClockSync's t1
  Status status;
  PoseService* svc = core_->service;
  try {
    switch (q.kind_case()) {
      case v1::Query::kGetPose: {
        std::optional<int64_t> at;
        if (q.get_pose().has_at_ns()) at = q.get_pose().at_ns();
        Result<ObjectPose> r = svc->GetPose(q.get_pose().name(), at);
        if (r.ok())
          ToProto(*r, reply->mutable_pose());
        else
          status = r.status();
        break;
      }
      case v1::Query::kListObjects:
        ToProto(svc->ListObjects(), reply->mutable_objects());
        break;
      case v1::Query::kGetStats: {
        DaemonStats stats = svc->GetStats();
        stats.server = core_->CurrentStats();
        ToProto(Stats{FlattenStats(stats)}, reply->mutable_stats());
        break;
      }
      case v1::Query::kGetWorld:
        ToProto(svc->GetWorld(), reply->mutable_world());
        break;
      case v1::Query::kTeach:
        StartTeach(q);  // replies later, from FinishTeach
        return;
      case v1::Query::kClockSync: {
        v1::ClockSyncResult* c = reply->mutable_clock();
        c->set_client_send_ns(q.clock_sync().client_send_ns());
        c->set_server_receive_ns(received_ns);
        break;
      }
      case v1::Query::kAuthenticate:  // answered by AnswerAccess
        break;
      case v1::Query::kSetParameter: {
        const v1::Query::SetParameter& sp = q.set_parameter();
        Result<Parameter> r = svc->SetParameter(sp.key(), sp.value());
        if (r.ok()) {
          CVBAR_LOG(kInfo, "net", "client %s%s set %s = %s", peer_.c_str(), NameSuffix().c_str(),
                    LogEscape(r->key).c_str(), LogEscape(r->value).c_str());
          ToProto(*r, reply->mutable_parameter());
        } else {
          status = r.status();
        }
        break;
      }
      case v1::Query::kListParameters:
        ToProto(svc->ListParameters(), reply->mutable_parameters());
        break;
      case v1::Query::kSwapBarrier:
        StartSwapBarrier(q);  // replies at the release, from FinishSwapBarrier
        return;
      case v1::Query::KIND_NOT_SET:
        status = Unimplemented("query kind not supported by this server (protocol version " +
                               std::to_string(kProtocolVersion) + ")");
        break;
    }
  } catch (const std::exception& e) {
    status = Internal(std::string("pose service failed: ") + e.what());
  } catch (...) {
    status = Internal("pose service failed with an unknown exception");
  }
  if (!status.ok()) ToProto(status, reply->mutable_error());
  if (reply->has_clock()) reply->mutable_clock()->set_server_send_ns(MonotonicNowNs());  // t2
  SendReply(&m);
}

void PoseSession::SendReply(v1::Message* m) {
  Buffer b = core_->Encode(*m);
  if (!b) {
    v1::Reply* reply = m->mutable_reply();
    const uint64_t id = reply->request_id();
    reply->Clear();
    reply->set_request_id(id);
    ToProto(ResourceExhausted("reply exceeds the maximum frame size of " +
                              std::to_string(core_->options.max_frame_bytes) + " bytes"),
            reply->mutable_error());
    b = core_->Encode(*m);
  }
  EnqueueControl(b);
}

void PoseSession::StartTeach(const v1::Query& q) {
  ++pending_replies_;
  auto called = std::make_shared<std::atomic<bool>>(false);
  auto done = [channel = core_->replies, weak = weak_from_this(), id = q.request_id(),
               called](Result<TeachResult> r) {
    if (called->exchange(true)) return;  // only the first answer counts
    channel->Post([weak, id, r = std::move(r)]() mutable {
      if (auto self = weak.lock()) self->FinishTeach(id, std::move(r));
    });
  };
  Status threw;
  try {
    core_->service->Teach(FromProto(q.teach()), done);
    return;
  } catch (const std::exception& e) {
    threw = Internal(std::string("pose service failed: ") + e.what());
  } catch (...) {
    threw = Internal("pose service failed with an unknown exception");
  }
  done(threw);  // no-op when the service answered before throwing
}

void PoseSession::FinishTeach(uint64_t request_id, Result<TeachResult> r) {
  --pending_replies_;
  if (closed_ || failing_) return;
  v1::Message m;
  v1::Reply* reply = m.mutable_reply();
  reply->set_request_id(request_id);
  if (r.ok())
    ToProto(*r, reply->mutable_teach());
  else
    ToProto(r.status(), reply->mutable_error());
  SendReply(&m);
  MaybeResumeReading();
}

void PoseSession::StartSwapBarrier(const v1::Query& q) {
  ++pending_replies_;
  const uint64_t id = q.request_id();
  Status s = core_->barriers.Report(this, FromProto(q.swap_barrier()),
                                    [weak = weak_from_this(), id](const SwapBarrierResult& r) {
                                      if (auto self = weak.lock()) self->FinishSwapBarrier(id, r);
                                    });
  if (s.ok()) return;
  --pending_replies_;
  v1::Message m;
  m.mutable_reply()->set_request_id(id);
  ToProto(s, m.mutable_reply()->mutable_error());
  SendReply(&m);
}

void PoseSession::FinishSwapBarrier(uint64_t request_id, const SwapBarrierResult& r) {
  --pending_replies_;
  if (closed_ || failing_) return;
  v1::Message m;
  m.mutable_reply()->set_request_id(request_id);
  ToProto(r, m.mutable_reply()->mutable_swap_barrier());
  SendReply(&m);
  // Not from here: a release answers several sessions in one pass, and this
  // one's next report must not reach the barriers in the middle of it.
  if (read_paused_)
    asio::post(core_->io, [self = shared_from_this()] { self->MaybeResumeReading(); });
}

// ---- access control ----

bool PoseSession::NeedsControl(const v1::Query& q) {
  return q.kind_case() == v1::Query::kTeach || q.kind_case() == v1::Query::kSetParameter;
}

bool PoseSession::FirstFromPeer(LogRateLimiter* limiter) const {
  return limiter->Allow(peer_address_, MonotonicNowNs());
}

bool PoseSession::AnswerAccess(const v1::Query& q) {
  const bool authenticate = q.kind_case() == v1::Query::kAuthenticate;
  if (!authenticate && role_ != Role::kNone && (role_ == Role::kControl || !NeedsControl(q)))
    return false;
  v1::Message m;
  v1::Reply* reply = m.mutable_reply();
  reply->set_request_id(q.request_id());
  Status status;
  if (authenticate && !core_->tokens) {
    reply->mutable_auth()->set_role(RoleName(role_));  // no tokens: everyone is control
  } else if (authenticate) {
    if (const AccessToken* t = MatchToken(*core_->tokens, q.authenticate().token())) {
      role_ = t->role;
      if (MayLog())
        CVBAR_LOG(kInfo, "net", "client %s authenticated: role %s%s", peer_.c_str(),
                  RoleName(role_), t->name.empty() ? "" : (", token '" + t->name + "'").c_str());
      reply->mutable_auth()->set_role(RoleName(role_));
    } else {
      ++core_->auth_failures;
      ++auth_failures_;
      if (FirstFromPeer(&core_->auth_logged))
        CVBAR_LOG(kWarn, "net", "client %s: wrong token (further failures from %s: once a minute)",
                  peer_.c_str(), peer_address_.c_str());
      status = Status(StatusCode::kUnauthenticated,
                      "authenticate: token not accepted (" + std::to_string(auth_failures_) +
                          " of " + std::to_string(kMaxAuthFailures) + " attempts)");
    }
  } else if (role_ == Role::kNone) {
    status = Status(StatusCode::kUnauthenticated,
                    "authenticate first: the server requires a token (Query.authenticate)");
  } else {
    ++core_->permission_denied;
    const char* what = q.kind_case() == v1::Query::kTeach ? "teach" : "set parameter";
    if (FirstFromPeer(&core_->denied_logged))
      CVBAR_LOG(kWarn, "net",
                "client %s%s: %s refused to a read token (further refusals to %s: once a minute)",
                peer_.c_str(), NameSuffix().c_str(), what, peer_address_.c_str());
    status = Status(StatusCode::kPermissionDenied,
                    std::string(what) + ": needs a control token, this session has role read");
  }
  if (auth_failures_ >= kMaxAuthFailures) {
    // The last wrong token is answered by the fatal Error alone.
    Fail(Status(StatusCode::kUnauthenticated,
                std::to_string(kMaxAuthFailures) + " wrong tokens: closing the connection"));
    return true;
  }
  if (!status.ok()) ToProto(status, reply->mutable_error());
  SendReply(&m);
  // Messages do not buy an unauthenticated client time: it must succeed
  // within hello_timeout_ms of connecting, or it leaves its slot.
  if (role_ != Role::kNone) hello_deadline_.reset();
  return true;
}

}  // namespace cvbar::net_internal
