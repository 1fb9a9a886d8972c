#include "server/net/send_pool.h"

#include <sys/socket.h>

#include <cerrno>

#include "server/base/status.h"

namespace cvbar {

SendPool::SendPool(int helpers) : helpers_(helpers) {
  CVBAR_CHECK(helpers >= 0 && helpers <= 16);
  for (int i = 0; i < helpers; ++i) threads_.emplace_back([this, i] { Work(i + 1); });
}

SendPool::~SendPool() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    stop_ = true;
  }
  start_.notify_all();
  for (std::thread& t : threads_) t.join();
}

void SendPool::Send(SendJob& job) {
  msghdr msg{};
  msg.msg_iov = const_cast<iovec*>(job.iov);
  msg.msg_iovlen = static_cast<size_t>(job.iov_count);
  ssize_t n;
  do {
    n = ::sendmsg(job.fd, &msg, MSG_DONTWAIT | MSG_NOSIGNAL);
  } while (n < 0 && errno == EINTR);
  job.sent = n < 0 ? 0 : static_cast<size_t>(n);
  job.error = n < 0 ? errno : 0;
}

void SendPool::Run(std::vector<SendJob>& jobs) {
  const size_t stride = static_cast<size_t>(helpers_) + 1;
  // Too few jobs to be worth a wake-up: all here.
  if (helpers_ == 0 || jobs.size() < 2 * stride) {
    for (SendJob& j : jobs) Send(j);
    return;
  }
  {
    std::lock_guard<std::mutex> lock(mu_);
    jobs_ = &jobs;
    finished_ = 0;
    ++generation_;
  }
  start_.notify_all();
  for (size_t i = 0; i < jobs.size(); i += stride) Send(jobs[i]);
  std::unique_lock<std::mutex> lock(mu_);
  done_.wait(lock, [&] { return finished_ == helpers_; });
  jobs_ = nullptr;
}

void SendPool::Work(int index) {
  unsigned seen = 0;
  std::unique_lock<std::mutex> lock(mu_);
  for (;;) {
    start_.wait(lock, [&] { return stop_ || generation_ != seen; });
    if (stop_) return;
    seen = generation_;
    std::vector<SendJob>& jobs = *jobs_;
    const size_t stride = static_cast<size_t>(helpers_) + 1;
    lock.unlock();
    for (size_t i = static_cast<size_t>(index); i < jobs.size(); i += stride) Send(jobs[i]);
    lock.lock();
    if (++finished_ == helpers_) done_.notify_one();
  }
}

}  // namespace cvbar
