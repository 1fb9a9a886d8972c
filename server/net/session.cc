// PoseSession (server/net/session.h): construction and Hello, the write
// queue (one non-blocking sendmsg, or the SendPool's batch during a fan-out;
// asynchronous writes for the rest), reading and framing errors, the
// deadlines' watchdog, and Fail/Close.
#include "server/net/session.h"

#include <netinet/in.h>
#include <netinet/tcp.h>
#include <sys/socket.h>

#include <chrono>
#include <exception>
#include <string>
#include <utility>

#include "proto/convert.h"
#include "proto/framing.h"
#include "server/base/clock.h"
#include "server/base/log.h"

namespace cvbar::net_internal {
namespace {

Status DeadlineExceeded(std::string m) {
  return Status(StatusCode::kDeadlineExceeded, std::move(m));
}

}  // namespace

PoseSession::PoseSession(ServerCore* core, tcp::socket socket)
    : core_(core),
      socket_(std::move(socket)),
      linger_(core->io),
      watchdog_(core->io),
      decoder_(FrameDecoder::Options{core->options.max_frame_bytes}),
      rate_timer_(core->io) {
  const PoseServer::Options& o = core->options;
  boost::system::error_code ec;
  const tcp::endpoint ep = socket_.remote_endpoint(ec);
  peer_ = ec ? std::string("?") : EndpointText(ep);
  peer_address_ = ec ? std::string("?") : ep.address().to_string();
  role_ = core->tokens ? Role::kNone : Role::kControl;
  socket_.set_option(tcp::no_delay(true), ec);
  if (o.send_buffer_bytes > 0)
    socket_.set_option(asio::socket_base::send_buffer_size(o.send_buffer_bytes), ec);
  if (o.keepalive_idle_s > 0) {
    socket_.set_option(asio::socket_base::keep_alive(true), ec);
    const int fd = socket_.native_handle();
    const bool ok =
        !ec && ::setsockopt(fd, IPPROTO_TCP, TCP_KEEPIDLE, &o.keepalive_idle_s, sizeof(int)) == 0 &&
        ::setsockopt(fd, IPPROTO_TCP, TCP_KEEPINTVL, &o.keepalive_interval_s, sizeof(int)) == 0 &&
        ::setsockopt(fd, IPPROTO_TCP, TCP_KEEPCNT, &o.keepalive_count, sizeof(int)) == 0;
    if (!ok) CVBAR_LOG(kWarn, "net", "client %s: could not set TCP keepalive", peer_.c_str());
  }
}

void PoseSession::Start() {
  const PoseServer::Options& o = core_->options;
  const Clock::time_point now = Clock::now();
  hello_deadline_ = now + std::chrono::milliseconds(o.hello_timeout_ms);
  if (o.idle_timeout_ms > 0) idle_deadline_ = now + std::chrono::milliseconds(o.idle_timeout_ms);
  ArmWatchdog();
  counted_ = true;
  const size_t n = ++core_->clients;
  if (MayLog())
    CVBAR_LOG(kInfo, "net", "client %s connected (%zu client%s)", peer_.c_str(), n,
              n == 1 ? "" : "s");
  v1::Message hello;
  try {
    ToProto(core_->service->Info(), hello.mutable_hello());
  } catch (const std::exception& e) {
    CVBAR_LOG(kError, "net", "PoseService::Info threw: %s", e.what());
  }
  if (hello.hello().protocol_version() == 0)
    hello.mutable_hello()->set_protocol_version(kProtocolVersion);
  hello.mutable_hello()->set_auth_required(core_->tokens.has_value());
  StartUdp(hello.mutable_hello());
  hello.mutable_hello()->set_server_time_ns(MonotonicNowNs());  // last: nearest the send
  EnqueueControl(core_->Encode(hello));
  ProcessInput();
}

void PoseSession::Reject(const Status& why) {
  if (MayLog())
    CVBAR_LOG(kWarn, "net", "client %s rejected: %s", peer_.c_str(), why.ToString().c_str());
  ++core_->rejected;
  Fail(why);
}

void PoseSession::Close(const std::string& reason) {
  if (closed_) return;
  closed_ = true;
  Uncount();
  core_->barriers.Leave(this);
  boost::system::error_code ec;
  socket_.shutdown(tcp::socket::shutdown_both, ec);
  socket_.close(ec);
  linger_.cancel();
  watchdog_.cancel();
  rate_timer_.cancel();
  pending_.reset();
  queue_.clear();
  udp_to_.reset();
  if (auto it = core_->udp_sessions.find(udp_nonce_);
      it != core_->udp_sessions.end() && it->second == this)
    core_->udp_sessions.erase(it);
  auto self = shared_from_this();
  core_->sessions.erase(self);
  const size_t n = core_->clients.load();
  if (MayLog())
    CVBAR_LOG(kInfo, "net", "client %s%s disconnected: %s (%zu client%s)%s", peer_.c_str(),
              NameSuffix().c_str(), reason.c_str(), n, n == 1 ? "" : "s",
              dropped_ ? (", " + std::to_string(dropped_) + " frames dropped").c_str() : "");
}

bool PoseSession::MayLog() {
  uint64_t withheld = 0;
  if (!core_->peer_log.Allow(peer_address_, MonotonicNowNs(), &withheld)) return false;
  if (withheld > 0)
    CVBAR_LOG(kWarn, "net", "client %s: %llu log lines about %s withheld (rate limit)",
              peer_.c_str(), static_cast<unsigned long long>(withheld), peer_address_.c_str());
  return true;
}

void PoseSession::Uncount() {
  if (!counted_) return;
  counted_ = false;
  --core_->clients;
  if (subscribed_) --core_->subscribers;
}

void PoseSession::MaybeResumeReading() {
  if (read_paused_ && queued_control() < kMaxQueuedControl) {
    read_paused_ = false;
    ProcessInput();
  }
}

// ---- the write queue ----

void PoseSession::EnqueueControl(const Buffer& b) {
  if (failing_ || closed_ || !b) return;
  queue_.push_back({Kind::kControl, b});
  MaybeWrite();
}

void PoseSession::EnqueueFrame(const Buffer& frame) {
  if (failing_ || closed_) return;
  if (queued_frames_ >= core_->options.max_queued_frames) {
    for (auto it = queue_.begin(); it != queue_.end(); ++it) {
      if (it->kind == Kind::kFrame) {
        queue_.erase(it);
        --queued_frames_;
        break;
      }
    }
    ++core_->dropped;
    if (dropped_++ == 0)
      CVBAR_LOG(kWarn, "net", "client %s%s reads too slowly: dropping its oldest frames",
                peer_.c_str(), NameSuffix().c_str());
  }
  queue_.push_back({Kind::kFrame, frame});
  ++queued_frames_;
  MaybeWrite();
}

void PoseSession::Fail(const Status& why) {
  if (failing_ || closed_) return;
  failing_ = true;
  fail_reason_ = "after error: " + why.ToString();
  core_->barriers.Leave(this);
  hello_deadline_.reset();  // linger_ms bounds the rest; write_deadline_ stays
  idle_deadline_.reset();
  Uncount();
  queue_.clear();
  queued_frames_ = 0;
  v1::Message m;
  ToProto(why, m.mutable_error());
  if (Buffer b = core_->Encode(m)) queue_.push_back({Kind::kControl, b});
  linger_.expires_after(std::chrono::milliseconds(core_->options.linger_ms));
  linger_.async_wait([self = shared_from_this()](const boost::system::error_code& ec) {
    if (!ec) self->Close(self->fail_reason_ + " (linger time over)");
  });
  MaybeWrite();
  if (!read_in_flight_) DoRead();
}

void PoseSession::MaybeWrite() {
  if (closed_ || write_in_flight_) return;
  if (queue_.empty()) {
    if (failing_ && !shut_send_) {
      shut_send_ = true;
      boost::system::error_code ec;
      socket_.shutdown(tcp::socket::shutdown_send, ec);
    }
    return;
  }
  writing_.clear();
  buffers_.clear();
  iov_.clear();
  for (auto& o : queue_) {
    buffers_.emplace_back(o.data->data(), o.data->size());
    iov_.push_back({const_cast<char*>(o.data->data()), o.data->size()});
    writing_.push_back(std::move(o.data));
  }
  queue_.clear();
  queued_frames_ = 0;
  write_in_flight_ = true;
  // Fast path: on a socket whose buffer has room (every live subscriber,
  // nearly always) one non-blocking sendmsg moves the whole queue, with
  // no asynchronous operation to start, complete and dispatch. During a
  // fan-out the send joins the frame's batch (ServerCore::DeliverFrame),
  // which the io thread and the SendPool's helpers share.
  if (core_->batching) {
    core_->batch.push_back(shared_from_this());
    return;
  }
  SendJob job = PendingSend();
  SendPool::Send(job);
  FinishSend(job);
}

SendJob PoseSession::PendingSend() {
  return {socket_.native_handle(), iov_.data(), static_cast<int>(iov_.size())};
}

void PoseSession::FinishSend(const SendJob& job) {
  if (closed_) return;
  if (job.error == 0 && job.sent == asio::buffer_size(buffers_)) {
    write_in_flight_ = false;
    writing_.clear();
    buffers_.clear();
    MaybeWrite();  // what was queued meanwhile, or the shutdown of a failing session
    // Not from here: FinishSend runs inside the input loop and the fan-out.
    if (read_paused_)
      asio::post(core_->io, [self = shared_from_this()] { self->MaybeResumeReading(); });
    return;
  }
  ConsumeFront(job.error == 0 ? job.sent : 0);
  written_ = 0;
  NoteWriteProgress();
  ArmWatchdog();
  // The completion condition sees every partial write: each one that moved
  // bytes pushes the write deadline back.
  asio::async_write(
      socket_, buffers_,
      [this](const boost::system::error_code& ec, size_t n) {
        if (n > written_) {
          written_ = n;
          NoteWriteProgress();
        }
        return asio::transfer_all()(ec, n);
      },
      [self = shared_from_this()](const boost::system::error_code& ec, size_t) {
        self->OnWrite(ec);
      });
}

void PoseSession::ConsumeFront(size_t n) {
  size_t i = 0;
  while (n > 0 && i < buffers_.size()) {
    const size_t take = std::min(n, buffers_[i].size());
    buffers_[i] += take;
    n -= take;
    if (buffers_[i].size() == 0) ++i;
  }
  buffers_.erase(buffers_.begin(), buffers_.begin() + static_cast<std::ptrdiff_t>(i));
}

void PoseSession::NoteWriteProgress() {
  write_deadline_ = Clock::now() + std::chrono::milliseconds(core_->options.write_timeout_ms);
}

void PoseSession::OnWrite(const boost::system::error_code& ec) {
  write_in_flight_ = false;
  writing_.clear();
  write_deadline_.reset();
  if (closed_) return;
  if (ec) {
    Close("write failed: " + ErrorText(ec));
    return;
  }
  MaybeWrite();
  MaybeResumeReading();
}

// ---- reading ----

void PoseSession::DoRead() {
  if (closed_ || read_in_flight_) return;
  read_in_flight_ = true;
  socket_.async_read_some(asio::buffer(read_buf_),
                          [self = shared_from_this()](const boost::system::error_code& ec,
                                                      size_t n) { self->OnRead(ec, n); });
}

void PoseSession::OnRead(const boost::system::error_code& ec, size_t n) {
  read_in_flight_ = false;
  if (closed_) return;
  if (ec) {
    if (failing_)
      Close(fail_reason_);
    else if (ec == asio::error::eof)
      Close("end of stream");
    else if (ec == asio::error::operation_aborted)
      Close("cancelled");
    else
      Close(ErrorText(ec));
    return;
  }
  if (failing_) {  // draining: discard
    DoRead();
    return;
  }
  if (core_->options.idle_timeout_ms > 0)
    idle_deadline_ = Clock::now() + std::chrono::milliseconds(core_->options.idle_timeout_ms);
  decoder_.Feed(read_buf_.data(), n);
  ProcessInput();
}

void PoseSession::ProcessInput() {
  v1::Message msg;
  while (!closed_ && !failing_) {
    if (queued_control() >= kMaxQueuedControl) {
      read_paused_ = true;
      return;
    }
    Result<bool> got = decoder_.Next(&msg);
    if (!got.ok()) {
      if (MayLog())
        CVBAR_LOG(kWarn, "net", "client %s%s: %s; disconnecting", peer_.c_str(),
                  NameSuffix().c_str(), got.status().ToString().c_str());
      ++core_->rejected;
      Fail(got.status());
      return;
    }
    if (!*got) break;
    Handle(msg);
  }
  if (!closed_ && !failing_) DoRead();
}

// ---- deadlines ----

void PoseSession::ArmWatchdog() {
  if (closed_) return;
  std::optional<Clock::time_point> next;
  for (const auto* d : {&hello_deadline_, &write_deadline_, &idle_deadline_})
    if (*d && (!next || **d < *next)) next = **d;
  if (!next || (watchdog_at_ && *watchdog_at_ <= *next)) return;
  watchdog_at_ = *next;
  watchdog_.expires_at(*next);  // cancels the previous wait
  watchdog_.async_wait([self = shared_from_this()](const boost::system::error_code& ec) {
    if (!ec) self->OnWatchdog();
  });
}

void PoseSession::OnWatchdog() {
  watchdog_at_.reset();
  if (closed_) return;
  const PoseServer::Options& o = core_->options;
  const Clock::time_point now = Clock::now();
  if (write_deadline_ && *write_deadline_ <= now) {
    // The peer does not read (or vanished): an Error could not get out.
    if (!failing_) CountTimeout();
    if (MayLog())
      CVBAR_LOG(kWarn, "net", "client %s%s: no write progress for %d ms; disconnecting",
                peer_.c_str(), NameSuffix().c_str(), o.write_timeout_ms);
    Close("write stalled for " + std::to_string(o.write_timeout_ms) + " ms");
    return;
  }
  if (hello_deadline_ && *hello_deadline_ <= now) {
    TimeOut(DeadlineExceeded("no message within hello_timeout_ms (" +
                             std::to_string(o.hello_timeout_ms) + " ms) of connecting"));
  } else if (idle_deadline_ && *idle_deadline_ <= now) {
    TimeOut(DeadlineExceeded("nothing received within idle_timeout_ms (" +
                             std::to_string(o.idle_timeout_ms) + " ms)"));
  }
  ArmWatchdog();
}

void PoseSession::TimeOut(const Status& why) {
  if (MayLog())
    CVBAR_LOG(kWarn, "net", "client %s%s: %s; disconnecting", peer_.c_str(), NameSuffix().c_str(),
              why.message().c_str());
  CountTimeout();
  Fail(why);
}

}  // namespace cvbar::net_internal
