// WsSession (http_internal.h): one WebSocket client of the console. Its
// outgoing queue is bounded in bytes (ws_queue_bytes, the message being
// written included) and latest-wins by key: a message with a key replaces a
// queued, not yet written one of that key in place (the one being written
// is not replaceable). A client whose queue is still over the bound, or
// whose current write has not finished within ws_stall_timeout_s, is
// dropped: the socket closed, OnClose called. Beast answers pings, sends
// keep-alive pings after idle_timeout_s / 2 of silence and fails the
// connection after idle_timeout_s; the close handshake is bounded by
// request_timeout_s.
#include <memory>
#include <string>
#include <utility>

#include "server/base/log.h"
#include "server/console/http_internal.h"

namespace cvbar::console_internal {

WsSession::WsSession(ConsoleCore* core, tcp::socket socket, ConnectionSlot slot, std::string peer,
                     std::string peer_address, Role role)
    : core_(core),
      ws_(std::move(socket)),
      slot_(std::move(slot)),
      peer_(std::move(peer)),
      peer_address_(std::move(peer_address)),
      role_(role),
      id_(core->next_ws_id++),
      stall_timer_(core->io) {}

void WsSession::Accept(Request request) {
  {
    // In the table from now on, so that Stop() finds a handshake in progress.
    std::lock_guard<std::mutex> lock(core_->ws_mu);
    core_->ws_sessions[id_] = shared_from_this();
  }
  websocket::stream_base::timeout timeout;
  timeout.handshake_timeout = Seconds(core_->options.request_timeout_s);
  timeout.idle_timeout = Seconds(core_->options.idle_timeout_s);
  timeout.keep_alive_pings = true;
  ws_.set_option(timeout);
  ws_.read_message_max(core_->options.ws_max_message_bytes);
  upgrade_ = std::move(request);
  ws_.async_accept(
      upgrade_, [self = shared_from_this()](const beast::error_code& ec) { self->OnAccept(ec); });
}

void WsSession::OnAccept(beast::error_code ec) {
  upgrade_ = Request();
  if (torn_down_) return;
  if (ec) {
    if (core_->MayLog(&core_->trouble_logged, peer_address_))
      CVBAR_LOG(kInfo, "console", "%s: WebSocket handshake failed: %s", peer_.c_str(),
                ErrorText(ec).c_str());
    return Teardown();
  }
  accepted_ = true;
  ++core_->ws_clients;
  {
    std::lock_guard<std::mutex> lock(mu_);
    open_ = true;
  }
  Read();
  core_->ws_handler->OnOpen(id_, role_);
}

void WsSession::Read() {
  ws_.async_read(read_buffer_, [self = shared_from_this()](const beast::error_code& ec, size_t) {
    self->OnRead(ec);
  });
}

void WsSession::OnRead(beast::error_code ec) {
  if (torn_down_) return;
  if (ec) {
    if (ec != websocket::error::closed && ec != asio::error::operation_aborted &&
        core_->MayLog(&core_->trouble_logged, peer_address_))
      CVBAR_LOG(kInfo, "console", "WebSocket %llu (%s) closed: %s",
                static_cast<unsigned long long>(id_), peer_.c_str(), ErrorText(ec).c_str());
    return Teardown();
  }
  if (ws_.got_text()) {
    const std::string text = beast::buffers_to_string(read_buffer_.data());
    read_buffer_.consume(read_buffer_.size());
    core_->ws_handler->OnMessage(id_, text);
  } else {
    read_buffer_.consume(read_buffer_.size());  // binary from a browser: nothing asks for it
  }
  if (!torn_down_) Read();
}

void WsSession::Enqueue(WsMessage message) {
  if (!message.data) return;
  const size_t bytes = message.data->size();
  bool drop = false, kick = false;
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (!open_) return;
    auto by_key = message.key.empty() ? by_key_.end() : by_key_.find(message.key);
    if (by_key != by_key_.end()) {  // latest wins, in the older one's place
      Out& queued = *by_key->second;
      queued_bytes_ = queued_bytes_ - queued.bytes + bytes;
      queued.message = std::move(message);
      queued.bytes = bytes;
      ++core_->ws_replaced;
    } else {
      std::string key = message.key;
      queue_.push_back(Out{std::move(message), bytes});
      queued_bytes_ += bytes;
      if (!key.empty()) by_key_.emplace(std::move(key), std::prev(queue_.end()));
    }
    if (queued_bytes_ > core_->options.ws_queue_bytes) {
      open_ = false;  // no more; the queue goes now, the socket on the io thread
      queue_.clear();
      by_key_.clear();
      queued_bytes_ = in_flight_bytes_;
      drop = true;
    } else if (!writing_ && !kick_posted_) {
      kick = kick_posted_ = true;
    }
  }
  if (drop) {
    asio::post(core_->io, [self = shared_from_this()] {
      self->Drop("its queue is over console.ws_queue_bytes");
    });
  } else if (kick) {
    asio::post(core_->io, [self = shared_from_this()] { self->Kick(); });
  }
}

void WsSession::Kick() {
  if (torn_down_ || close_started_) return;
  {
    std::lock_guard<std::mutex> lock(mu_);
    kick_posted_ = false;
    if (writing_ || queue_.empty()) return;
    Out& front = queue_.front();
    if (!front.message.key.empty()) {
      auto it = by_key_.find(front.message.key);
      if (it != by_key_.end() && it->second == queue_.begin()) by_key_.erase(it);
    }
    in_flight_ = std::move(front);
    queue_.pop_front();
    in_flight_bytes_ = in_flight_.bytes;
    writing_ = true;
  }
  ws_.binary(in_flight_.message.binary);
  const uint64_t gen = ++write_gen_;
  stall_timer_.expires_after(Seconds(core_->options.ws_stall_timeout_s));
  stall_timer_.async_wait([self = shared_from_this(), gen](const beast::error_code& ec) {
    if (!ec && gen == self->write_gen_)
      self->Drop("a write stalled past console.ws_stall_timeout_s");
  });
  ws_.async_write(asio::buffer(*in_flight_.message.data),
                  [self = shared_from_this()](const beast::error_code& ec, size_t bytes) {
                    self->OnWritten(ec, bytes);
                  });
}

void WsSession::OnWritten(beast::error_code ec, size_t bytes) {
  ++write_gen_;
  stall_timer_.cancel();
  core_->bytes_sent += bytes;
  {
    std::lock_guard<std::mutex> lock(mu_);
    queued_bytes_ -= in_flight_bytes_;
    in_flight_bytes_ = 0;
    writing_ = false;
  }
  in_flight_ = Out();
  if (torn_down_) return;
  if (ec) {
    Abort();
    return Teardown();
  }
  if (close_wanted_) return StartClose();
  Kick();
}

void WsSession::Close() {
  if (torn_down_ || close_wanted_) return;
  close_wanted_ = true;
  bool writing;
  {
    std::lock_guard<std::mutex> lock(mu_);
    open_ = false;
    queue_.clear();
    by_key_.clear();
    queued_bytes_ = in_flight_bytes_;
    writing = writing_;
  }
  if (!accepted_) return Teardown();
  if (!writing) StartClose();  // else once the write ends
}

void WsSession::StartClose() {
  close_started_ = true;
  // The read loop ends with websocket::error::closed (or the handshake
  // timeout), and tears down.
  ws_.async_close(websocket::close_code::normal,
                  [self = shared_from_this()](const beast::error_code& ec) {
                    if (ec) self->Abort();
                  });
}

void WsSession::Drop(const char* why) {
  if (torn_down_) return;
  ++core_->ws_dropped;
  if (core_->MayLog(&core_->trouble_logged, peer_address_))
    CVBAR_LOG(kWarn, "console", "WebSocket %llu (%s) dropped: %s",
              static_cast<unsigned long long>(id_), peer_.c_str(), why);
  Abort();
  Teardown();
}

void WsSession::Abort() {
  beast::error_code ec;
  beast::get_lowest_layer(ws_).close(ec);
}

void WsSession::Teardown() {
  if (torn_down_) return;
  torn_down_ = true;
  {
    std::lock_guard<std::mutex> lock(mu_);
    open_ = false;
    queue_.clear();
    by_key_.clear();
    queued_bytes_ = in_flight_bytes_;
  }
  {
    std::lock_guard<std::mutex> lock(core_->ws_mu);
    core_->ws_sessions.erase(id_);
  }
  ++write_gen_;
  stall_timer_.cancel();
  Abort();  // pending operations end; the last handler frees the session
  if (accepted_) {
    --core_->ws_clients;
    core_->ws_handler->OnClose(id_);
  }
}

}  // namespace cvbar::console_internal
