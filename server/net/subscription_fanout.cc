// Subscription fan-out: published frames and world snapshots from the
// handoff queues to every subscriber (ServerCore), and each subscriber's
// options -- object filter, by_id descriptions, the rate gate's latest-wins
// slot (PoseSession). The pure pieces are server/net/subscription.h.
#include <exception>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "server/base/clock.h"
#include "server/base/log.h"
#include "server/net/session.h"
#include "server/net/subscription.h"

namespace cvbar::net_internal {

bool PoseSession::ApplySubscription(const v1::Subscribe& s) {
  SubscriptionOptions o = SubscriptionOptions::FromProto(s);
  if (Status st = o.Check(); !st.ok()) {
    if (MayLog())
      CVBAR_LOG(kWarn, "net", "client %s: %s; disconnecting", peer_.c_str(), st.ToString().c_str());
    ++core_->rejected;
    Fail(st);
    return false;
  }
  if (o.udp_port == 0) udp_to_.reset();  // back to TCP; else a proven endpoint stays
  sub_ = std::move(o);
  filter_ = ObjectFilter(sub_);
  gate_ = RateGate(sub_.max_rate_hz);
  pending_.reset();
  return true;
}

void PoseSession::SendDescriptionsOnSubscribe() {
  std::vector<std::string> names;
  try {
    for (const ObjectInfo& o : core_->service->ListObjects()) names.push_back(o.name);
  } catch (...) {
  }
  if (core_->object_ids.Register(names))
    core_->BroadcastDescriptions();
  else
    EnqueueDescriptions(core_->DescriptionsMessage());
}

void PoseSession::OfferFrame(const std::shared_ptr<FrameEncodings>& encodings, int64_t now_ns) {
  if (failing_ || closed_) return;
  if (pending_) {  // superseded before its slot came
    pending_.reset();
    ++core_->rate_limited;
  }
  if (!gate_.Admit(now_ns)) {
    pending_ = encodings;
    ArmRateTimer(now_ns);
    return;
  }
  if (SharedBytes payload = encodings->For(filter_, core_->object_ids)) SendFrame(*payload);
}

void PoseSession::EnqueueDescriptions(const Buffer& b) {
  if (failing_ || closed_ || !b) return;
  for (auto it = queue_.begin(); it != queue_.end(); ++it) {
    if (it->kind == Kind::kDescriptions) {
      queue_.erase(it);
      break;
    }
  }
  queue_.push_back({Kind::kDescriptions, b});
  MaybeWrite();
}

void PoseSession::EnqueueWorld(const Buffer& world) {
  if (failing_ || closed_) return;
  for (auto it = queue_.begin(); it != queue_.end(); ++it) {
    if (it->kind == Kind::kWorld) {
      queue_.erase(it);
      break;
    }
  }
  queue_.push_back({Kind::kWorld, world});
  MaybeWrite();
}

void PoseSession::ArmRateTimer(int64_t now_ns) {
  if (rate_timer_armed_) return;
  rate_timer_armed_ = true;
  rate_timer_.expires_after(std::chrono::nanoseconds(gate_.next_slot_ns() - now_ns));
  rate_timer_.async_wait(
      [self = shared_from_this()](const boost::system::error_code& ec) { self->OnRateTimer(ec); });
}

void PoseSession::OnRateTimer(const boost::system::error_code& ec) {
  rate_timer_armed_ = false;
  if (ec || closed_ || failing_ || !pending_) return;
  const int64_t now = MonotonicNowNs();
  if (!gate_.Admit(now)) {
    ArmRateTimer(now);
    return;
  }
  std::shared_ptr<FrameEncodings> frame = std::move(pending_);
  pending_.reset();
  if (SharedBytes payload = frame->For(filter_, core_->object_ids)) SendFrame(*payload);
}

Buffer ServerCore::DescriptionsMessage() {
  std::vector<ObjectInfo> known;
  try {
    known = service->ListObjects();
  } catch (const std::exception& e) {
    CVBAR_LOG(kError, "net", "PoseService::ListObjects threw: %s", e.what());
  } catch (...) {
  }
  v1::Message m;
  BuildDescriptions(object_ids, known, m.mutable_descriptions());
  return Encode(m);
}

void ServerCore::BroadcastDescriptions() {
  Buffer b = DescriptionsMessage();
  for (const auto& s : sessions)
    if (s->subscribed() && s->subscription().by_id) s->EnqueueDescriptions(b);
}

void ServerCore::DrainPublished() {
  for (const auto& f : published.Take()) DeliverFrame(f);
}

void ServerCore::DrainPublishedWorld() {
  for (const Buffer& world : published_world.Take()) {  // one (capacity 1)
    last_world = world;
    for (const auto& s : sessions)
      if (s->subscribed()) s->EnqueueWorld(world);
  }
}

void ServerCore::DeliverFrame(const std::shared_ptr<FrameEncodings>& encodings) {
  // by_id frames need ids for every name first; a new name is a new object
  // set, so by_id subscribers get descriptions before the frame.
  bool by_id = false;
  for (const auto& s : sessions) by_id = by_id || (s->subscribed() && s->filter().by_id());
  if (by_id) {
    std::vector<std::string> names;
    for (const v1::ObjectPose& o : encodings->frame().objects()) names.push_back(o.name());
    if (object_ids.Register(names)) BroadcastDescriptions();
  }
  const int64_t now = MonotonicNowNs();
  batching = send_pool.helpers() > 0;
  for (const auto& s : sessions)
    if (s->subscribed()) s->OfferFrame(encodings, now);
  batching = false;
  if (batch.empty()) return;
  batch_jobs.clear();
  for (const auto& s : batch) batch_jobs.push_back(s->PendingSend());
  send_pool.Run(batch_jobs);
  for (size_t i = 0; i < batch.size(); ++i) batch[i]->FinishSend(batch_jobs[i]);
  batch.clear();
}

}  // namespace cvbar::net_internal
