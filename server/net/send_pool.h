// SendPool: helper threads that share one fan-out's socket writes with the
// io thread.
//
// A published frame goes to every subscriber as one non-blocking sendmsg
// each. On loopback or a fast LAN that call is the whole cost (about 5 us:
// the kernel also queues the data at the receiver and wakes it), so with 64
// subscribers the last one waits for the 63 sends before it. Run() splits a
// batch of sends over the caller and the helpers, round robin, and returns
// when every send is done; each job records what its sendmsg moved, and the
// caller finishes the sessions on its own thread afterwards (partial writes
// go asynchronous there). Only the socket call runs on a helper, on a socket
// no other thread touches during Run(), so the sessions stay single-threaded.
//
//   SendPool pool(1);                      // one helper: two threads send
//   pool.Run(jobs);                        // jobs[i].sent, jobs[i].error filled
#pragma once

#include <sys/uio.h>

#include <condition_variable>
#include <cstddef>
#include <mutex>
#include <thread>
#include <vector>

namespace cvbar {

struct SendJob {
  int fd = -1;
  const iovec* iov = nullptr;
  int iov_count = 0;
  // Filled by Run(): bytes sent (0 on error or EAGAIN) and errno (0: none).
  size_t sent = 0;
  int error = 0;
};

class SendPool {
 public:
  // helpers in [0, 16]; 0: Run() sends everything on the caller's thread.
  explicit SendPool(int helpers);
  ~SendPool();  // joins the helpers
  SendPool(const SendPool&) = delete;
  SendPool& operator=(const SendPool&) = delete;

  int helpers() const { return helpers_; }
  // Sends every job (sendmsg, MSG_DONTWAIT | MSG_NOSIGNAL); job i runs on
  // thread i mod (helpers + 1), thread 0 being the caller. One caller at a time.
  void Run(std::vector<SendJob>& jobs);
  // One job on the caller's thread.
  static void Send(SendJob& job);

 private:
  void Work(int index);
  const int helpers_;
  std::vector<std::thread> threads_;
  std::mutex mu_;
  std::condition_variable start_, done_;
  std::vector<SendJob>* jobs_ = nullptr;  // the batch of the current Run()
  unsigned generation_ = 0;               // bumped per Run()
  int finished_ = 0;                      // helpers done with this generation
  bool stop_ = false;
};

}  // namespace cvbar
