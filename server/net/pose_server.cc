#include "server/net/pose_server.h"

#include <array>
#include <atomic>
#include <boost/asio.hpp>
#include <cctype>
#include <chrono>
#include <deque>
#include <exception>
#include <optional>
#include <set>
#include <thread>
#include <vector>

#include "proto/convert.h"
#include "proto/framing.h"
#include "server/base/clock.h"
#include "server/base/log.h"

namespace cvbar {
namespace {

namespace asio = boost::asio;
using tcp = asio::ip::tcp;
using Buffer = std::shared_ptr<const std::string>;

// A client with this many replies (or other control messages) queued is not
// read from until it drains them.
constexpr size_t kMaxQueuedControl = 32;
constexpr size_t kReadChunkBytes = 16 * 1024;

// "Address already in use" -> "address already in use".
std::string ErrorText(const boost::system::error_code& ec) {
  std::string s = ec.message();
  if (!s.empty()) s[0] = static_cast<char>(std::tolower(static_cast<unsigned char>(s[0])));
  return s;
}

std::string EndpointText(const tcp::endpoint& ep) {
  const std::string addr = ep.address().to_string();
  const std::string host = ep.address().is_v6() ? "[" + addr + "]" : addr;
  return host + ":" + std::to_string(ep.port());
}

class PoseSession;

// Server state shared by the sessions (PoseServer::Impl is this).
struct ServerCore {
  PoseService* service;
  PoseServer::Options options;
  asio::io_context io;
  tcp::acceptor acceptor{io};
  asio::steady_timer accept_retry{io};
  std::thread thread;
  std::atomic<bool> running{false};
  std::atomic<int> bound_port{0};
  std::atomic<size_t> clients{0};      // sessions in good standing
  std::atomic<size_t> subscribers{0};  // subscribed sessions in good standing
  std::atomic<uint64_t> dropped{0};
  std::atomic<int64_t> oversize_warned_ns{0};
  // io thread only:
  std::set<std::shared_ptr<PoseSession>> sessions;
  Buffer last_world;
  std::optional<asio::executor_work_guard<asio::io_context::executor_type>> work;

  ServerCore(PoseService* s, PoseServer::Options o) : service(s), options(std::move(o)) {}
  void Run();
  void DoAccept();
  void DoStop();
  Buffer Encode(const v1::Message& m) const;
};

// One client connection. Lives in Impl::sessions and in the handlers it has
// in flight; every member is touched on the io thread only.
class PoseSession : public std::enable_shared_from_this<PoseSession> {
 public:
  PoseSession(ServerCore* core, tcp::socket socket)
      : core_(core),
        socket_(std::move(socket)),
        linger_(core->io),
        decoder_(FrameDecoder::Options{core->options.max_frame_bytes}) {
    boost::system::error_code ec;
    const tcp::endpoint ep = socket_.remote_endpoint(ec);
    peer_ = ec ? std::string("?") : EndpointText(ep);
    socket_.set_option(tcp::no_delay(true), ec);
    if (core->options.send_buffer_bytes > 0)
      socket_.set_option(asio::socket_base::send_buffer_size(core->options.send_buffer_bytes), ec);
  }

  // Registers, sends Hello and starts reading.
  void Start() {
    counted_ = true;
    const size_t n = ++core_->clients;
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
    EnqueueControl(core_->Encode(hello));
    ProcessInput();
  }

  // Sends only an Error (e.g. the server is full), then closes.
  void Reject(const Status& why) {
    CVBAR_LOG(kWarn, "net", "client %s rejected: %s", peer_.c_str(), why.ToString().c_str());
    Fail(why);
  }

  bool subscribed() const { return subscribed_ && !failing_ && !closed_; }

  void EnqueueFrame(const Buffer& frame) {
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

  void EnqueueWorld(const Buffer& world) {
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

  // Closes the socket now; the session leaves the server.
  void Close(const std::string& reason) {
    if (closed_) return;
    closed_ = true;
    Uncount();
    boost::system::error_code ec;
    socket_.shutdown(tcp::socket::shutdown_both, ec);
    socket_.close(ec);
    linger_.cancel();
    queue_.clear();
    auto self = shared_from_this();
    core_->sessions.erase(self);
    const size_t n = core_->clients.load();
    CVBAR_LOG(kInfo, "net", "client %s%s disconnected: %s (%zu client%s)%s", peer_.c_str(),
              NameSuffix().c_str(), reason.c_str(), n, n == 1 ? "" : "s",
              dropped_ ? (", " + std::to_string(dropped_) + " frames dropped").c_str() : "");
  }

 private:
  enum class Kind { kControl, kFrame, kWorld };
  struct Out {
    Kind kind;
    Buffer data;
  };

  std::string NameSuffix() const { return client_name_.empty() ? "" : " ('" + client_name_ + "')"; }

  void Uncount() {
    if (!counted_) return;
    counted_ = false;
    --core_->clients;
    if (subscribed_) --core_->subscribers;
  }

  size_t queued_control() const { return queue_.size() - queued_frames_; }

  void EnqueueControl(const Buffer& b) {
    if (failing_ || closed_ || !b) return;
    queue_.push_back({Kind::kControl, b});
    MaybeWrite();
  }

  // Protocol error (or rejection): the queue is replaced by one Error, the
  // write side is shut once it is sent, and the socket is drained (so the
  // peer sees the Error instead of a reset) until EOF or linger_ms.
  void Fail(const Status& why) {
    if (failing_ || closed_) return;
    failing_ = true;
    fail_reason_ = "after error: " + why.ToString();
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

  void MaybeWrite() {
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
    for (auto& o : queue_) {
      buffers_.emplace_back(o.data->data(), o.data->size());
      writing_.push_back(std::move(o.data));
    }
    queue_.clear();
    queued_frames_ = 0;
    write_in_flight_ = true;
    asio::async_write(socket_, buffers_,
                      [self = shared_from_this()](const boost::system::error_code& ec, size_t) {
                        self->OnWrite(ec);
                      });
  }

  void OnWrite(const boost::system::error_code& ec) {
    write_in_flight_ = false;
    writing_.clear();
    if (closed_) return;
    if (ec) {
      Close("write failed: " + ErrorText(ec));
      return;
    }
    MaybeWrite();
    if (read_paused_ && queued_control() < kMaxQueuedControl) {
      read_paused_ = false;
      ProcessInput();
    }
  }

  void DoRead() {
    if (closed_ || read_in_flight_) return;
    read_in_flight_ = true;
    socket_.async_read_some(asio::buffer(read_buf_),
                            [self = shared_from_this()](const boost::system::error_code& ec,
                                                        size_t n) { self->OnRead(ec, n); });
  }

  void OnRead(const boost::system::error_code& ec, size_t n) {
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
    decoder_.Feed(read_buf_.data(), n);
    ProcessInput();
  }

  // Handles buffered frames until the decoder needs more (then reads) or the
  // control queue is full (then pauses reading until writes drain it).
  void ProcessInput() {
    v1::Message msg;
    while (!closed_ && !failing_) {
      if (queued_control() >= kMaxQueuedControl) {
        read_paused_ = true;
        return;
      }
      Result<bool> got = decoder_.Next(&msg);
      if (!got.ok()) {
        CVBAR_LOG(kWarn, "net", "client %s%s: %s; disconnecting", peer_.c_str(),
                  NameSuffix().c_str(), got.status().ToString().c_str());
        Fail(got.status());
        return;
      }
      if (!*got) break;
      Handle(msg);
    }
    if (!closed_ && !failing_) DoRead();
  }

  void Handle(const v1::Message& msg) {
    switch (msg.body_case()) {
      case v1::Message::kSubscribe:
        if (!subscribed_) {
          subscribed_ = true;
          ++core_->subscribers;
        }
        client_name_ = msg.subscribe().client_name();
        CVBAR_LOG(kInfo, "net", "client %s%s subscribed", peer_.c_str(), NameSuffix().c_str());
        if (core_->last_world) EnqueueWorld(core_->last_world);
        break;
      case v1::Message::kQuery:
        Answer(msg.query());
        break;
      case v1::Message::kError:
        Close("client sent error: " + FromProto(msg.error()).ToString());
        break;
      default:
        // Unknown bodies (from a newer peer) and server-to-client messages
        // are ignored: only Queries require an answer.
        CVBAR_LOG(kDebug, "net", "client %s: ignoring message body %d", peer_.c_str(),
                  static_cast<int>(msg.body_case()));
        break;
    }
  }

  void Answer(const v1::Query& q) {
    v1::Message m;
    v1::Reply* reply = m.mutable_reply();
    reply->set_request_id(q.request_id());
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
        case v1::Query::kGetStats:
          ToProto(svc->GetStats(), reply->mutable_stats());
          break;
        case v1::Query::kGetWorld:
          ToProto(svc->GetWorld(), reply->mutable_world());
          break;
        case v1::Query::kTeach: {
          Result<TeachResult> r = svc->Teach(FromProto(q.teach()));
          if (r.ok())
            ToProto(*r, reply->mutable_teach());
          else
            status = r.status();
          break;
        }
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
    Buffer b = core_->Encode(m);
    if (!b) {  // reply larger than a frame
      reply->Clear();
      reply->set_request_id(q.request_id());
      ToProto(ResourceExhausted("reply exceeds the maximum frame size of " +
                                std::to_string(core_->options.max_frame_bytes) + " bytes"),
              reply->mutable_error());
      b = core_->Encode(m);
    }
    EnqueueControl(b);
  }

  ServerCore* core_;
  tcp::socket socket_;
  asio::steady_timer linger_;
  FrameDecoder decoder_;
  std::string peer_;
  std::string client_name_;
  std::string fail_reason_;
  std::array<char, kReadChunkBytes> read_buf_;
  std::deque<Out> queue_;
  size_t queued_frames_ = 0;
  std::vector<Buffer> writing_;  // keeps the in-flight buffers alive
  std::vector<asio::const_buffer> buffers_;
  uint64_t dropped_ = 0;
  bool counted_ = false;
  bool subscribed_ = false;
  bool read_in_flight_ = false;
  bool read_paused_ = false;
  bool write_in_flight_ = false;
  bool failing_ = false;
  bool shut_send_ = false;
  bool closed_ = false;
};

Buffer ServerCore::Encode(const v1::Message& m) const {
  auto out = std::make_shared<std::string>();
  if (Status s = AppendFrame(m, out.get(), options.max_frame_bytes); !s.ok()) {
    CVBAR_LOG(kWarn, "net", "not sending a message: %s", s.ToString().c_str());
    return nullptr;
  }
  return out;
}

void ServerCore::Run() {
  for (;;) {
    try {
      io.run();
      return;
    } catch (const std::exception& e) {  // handlers do not throw; belt and braces
      CVBAR_LOG(kError, "net", "io handler threw: %s", e.what());
    } catch (...) {
      CVBAR_LOG(kError, "net", "io handler threw an unknown exception");
    }
  }
}

void ServerCore::DoAccept() {
  acceptor.async_accept([this](const boost::system::error_code& ec, tcp::socket socket) {
    if (!acceptor.is_open()) return;
    if (ec) {
      if (ec == asio::error::operation_aborted) return;
      // E.g. out of file descriptors: back off instead of spinning.
      CVBAR_LOG(kWarn, "net", "accept failed: %s", ErrorText(ec).c_str());
      accept_retry.expires_after(std::chrono::milliseconds(100));
      accept_retry.async_wait([this](const boost::system::error_code& e) {
        if (!e && acceptor.is_open()) DoAccept();
      });
      return;
    }
    auto session = std::make_shared<PoseSession>(this, std::move(socket));
    sessions.insert(session);
    if (clients.load() >= static_cast<size_t>(options.max_clients)) {
      session->Reject(ResourceExhausted("server is full (" + std::to_string(options.max_clients) +
                                        " clients)"));
    } else {
      session->Start();
    }
    DoAccept();
  });
}

void ServerCore::DoStop() {
  boost::system::error_code ec;
  acceptor.close(ec);
  accept_retry.cancel();
  auto copy = sessions;
  for (const auto& s : copy) s->Close("server stopping");
  sessions.clear();
  last_world.reset();
  work.reset();
}

}  // namespace

struct PoseServer::Impl : ServerCore {
  using ServerCore::ServerCore;
};

Status PoseServer::Options::Check() const {
  if (bind_address.empty()) return InvalidArgument("pose_server.bind_address: must not be empty");
  if (port < 0 || port > 65535)
    return InvalidArgument("pose_server.port: must be in [0, 65535], got " + std::to_string(port));
  if (max_clients < 1)
    return InvalidArgument("pose_server.max_clients: must be >= 1, got " +
                           std::to_string(max_clients));
  if (max_queued_frames < 1) return InvalidArgument("pose_server.max_queued_frames: must be >= 1");
  if (max_frame_bytes < 1024 || max_frame_bytes > (size_t{1} << 30))
    return InvalidArgument("pose_server.max_frame_bytes: must be in [1024, 2^30], got " +
                           std::to_string(max_frame_bytes));
  if (send_buffer_bytes < 0)
    return InvalidArgument("pose_server.send_buffer_bytes: must be >= 0 (0: OS default), got " +
                           std::to_string(send_buffer_bytes));
  if (linger_ms < 0)
    return InvalidArgument("pose_server.linger_ms: must be >= 0, got " + std::to_string(linger_ms));
  return OkStatus();
}

PoseServer::PoseServer(PoseService* service, Options options)
    : impl_(std::make_unique<Impl>(service, std::move(options))) {
  CVBAR_CHECK(service != nullptr);
}

PoseServer::~PoseServer() {
  Stop();
  // Phase 2: the io thread is joined; sessions, acceptor and io_context are
  // freed with impl_.
}

Status PoseServer::Start() {
  Impl& d = *impl_;
  if (d.running.load()) return FailedPrecondition("pose server: already started");
  CVBAR_RETURN_IF_ERROR(d.options.Check());
  boost::system::error_code ec;
  const asio::ip::address address = asio::ip::make_address(d.options.bind_address, ec);
  if (ec)
    return InvalidArgument("pose_server.bind_address: '" + d.options.bind_address +
                           "' is not an IP address");
  const tcp::endpoint endpoint(address, static_cast<uint16_t>(d.options.port));
  const std::string where = EndpointText(endpoint);
  auto fail = [&](const std::string& what) {
    boost::system::error_code ignored;
    d.acceptor.close(ignored);
    return Unavailable(where + ": " + what);
  };
  d.acceptor.open(endpoint.protocol(), ec);
  if (ec) return fail(ErrorText(ec));
  // SO_REUSEADDR lets a restarted daemon bind while old connections sit in
  // TIME_WAIT; it does not let two listeners share a port on Linux.
  d.acceptor.set_option(tcp::acceptor::reuse_address(true), ec);
  d.acceptor.bind(endpoint, ec);
  if (ec) return fail(ErrorText(ec));
  d.acceptor.listen(asio::socket_base::max_listen_connections, ec);
  if (ec) return fail(ErrorText(ec));
  d.bound_port = d.acceptor.local_endpoint(ec).port();

  d.io.restart();
  d.work.emplace(d.io.get_executor());
  d.running = true;
  d.DoAccept();
  d.thread = std::thread([&d] { d.Run(); });
  CVBAR_LOG(
      kInfo, "net", "pose server listening on %s",
      EndpointText(tcp::endpoint(address, static_cast<uint16_t>(d.bound_port.load()))).c_str());
  return OkStatus();
}

int PoseServer::port() const { return impl_->bound_port.load(); }
bool PoseServer::running() const { return impl_->running.load(); }
size_t PoseServer::client_count() const { return impl_->clients.load(); }
uint64_t PoseServer::frames_dropped() const { return impl_->dropped.load(); }

void PoseServer::Publish(const PoseFrame& frame) {
  Impl* d = impl_.get();
  if (!d->running.load() || d->subscribers.load() == 0) return;
  v1::Message m;
  ToProto(frame, m.mutable_pose_frame());
  auto out = std::make_shared<std::string>();
  if (Status s = AppendFrame(m, out.get(), d->options.max_frame_bytes); !s.ok()) {
    const int64_t now = MonotonicNowNs();
    int64_t last = d->oversize_warned_ns.load();
    if (now - last > 1'000'000'000 && d->oversize_warned_ns.compare_exchange_strong(last, now))
      CVBAR_LOG(kWarn, "net", "PoseFrame %llu not published: %s",
                static_cast<unsigned long long>(frame.seq), s.ToString().c_str());
    return;
  }
  Buffer buf = std::move(out);
  asio::post(d->io, [d, buf] {
    for (const auto& s : d->sessions)
      if (s->subscribed()) s->EnqueueFrame(buf);
  });
}

void PoseServer::PublishWorld(const WorldSnapshot& world) {
  Impl* d = impl_.get();
  if (!d->running.load()) return;
  v1::Message m;
  ToProto(world, m.mutable_world());
  Buffer buf = d->Encode(m);
  if (!buf) return;
  asio::post(d->io, [d, buf] {
    d->last_world = buf;
    for (const auto& s : d->sessions)
      if (s->subscribed()) s->EnqueueWorld(buf);
  });
}

void PoseServer::Stop() {
  Impl& d = *impl_;
  if (!d.thread.joinable()) return;
  CVBAR_CHECK(std::this_thread::get_id() != d.thread.get_id());  // not from a handler
  d.running = false;
  // Phase 1: close everything on the io thread; run() returns once the
  // aborted handlers have run and released their sessions.
  asio::post(d.io, [&d] { d.DoStop(); });
  d.thread.join();
  d.bound_port = 0;
  d.subscribers = 0;
}

}  // namespace cvbar
