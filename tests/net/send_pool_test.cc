#include "server/net/send_pool.h"

#include <fcntl.h>
#include <gtest/gtest.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <string>
#include <vector>

namespace cvbar {
namespace {

struct Pair {
  int send = -1, recv = -1;
  ~Pair() {
    if (send >= 0) close(send);
    if (recv >= 0) close(recv);
  }
};

void MakePairs(std::vector<Pair>& pairs) {
  for (Pair& p : pairs) {
    int fds[2];
    ASSERT_EQ(socketpair(AF_UNIX, SOCK_STREAM, 0, fds), 0);
    p.send = fds[0];
    p.recv = fds[1];
  }
}

std::string ReadAll(int fd, size_t n) {
  std::string out(n, '\0');
  size_t got = 0;
  while (got < n) {
    const ssize_t r = read(fd, out.data() + got, n - got);
    if (r <= 0) break;
    got += static_cast<size_t>(r);
  }
  out.resize(got);
  return out;
}

// Every job of a batch is sent once, by whichever thread, with its own bytes
// (header and body as two iovecs, as the server sends frame and tail).
TEST(SendPool, SendsEveryJobOfABatchOnce) {
  for (int helpers : {0, 1, 3}) {
    SendPool pool(helpers);
    std::vector<Pair> pairs(37);
    MakePairs(pairs);
    std::vector<std::string> heads, bodies;
    for (size_t i = 0; i < pairs.size(); ++i) {
      heads.push_back("frame " + std::to_string(i) + ":");
      bodies.push_back(std::string(100 + i, char('a' + i % 26)));
    }
    std::vector<iovec> iov(2 * pairs.size());
    for (int round = 0; round < 3; ++round) {
      std::vector<SendJob> jobs;
      for (size_t i = 0; i < pairs.size(); ++i) {
        iov[2 * i] = {heads[i].data(), heads[i].size()};
        iov[2 * i + 1] = {bodies[i].data(), bodies[i].size()};
        jobs.push_back({pairs[i].send, &iov[2 * i], 2});
      }
      pool.Run(jobs);
      for (size_t i = 0; i < pairs.size(); ++i) {
        const size_t n = heads[i].size() + bodies[i].size();
        EXPECT_EQ(jobs[i].error, 0) << "helpers " << helpers << " job " << i;
        EXPECT_EQ(jobs[i].sent, n);
        EXPECT_EQ(ReadAll(pairs[i].recv, n), heads[i] + bodies[i]);
      }
    }
  }
}

// A full socket reports EAGAIN (nothing sent, the caller goes asynchronous);
// a closed peer reports EPIPE without raising SIGPIPE; the other jobs of the
// batch are unaffected.
TEST(SendPool, ReportsFullAndClosedSocketsPerJob) {
  SendPool pool(1);
  std::vector<Pair> pairs(6);
  MakePairs(pairs);
  // Fill pair 1's socket buffer.
  const int flags = fcntl(pairs[1].send, F_GETFL);
  ASSERT_EQ(fcntl(pairs[1].send, F_SETFL, flags | O_NONBLOCK), 0);
  std::string chunk(65536, 'x');
  while (write(pairs[1].send, chunk.data(), chunk.size()) > 0) {
  }
  ASSERT_EQ(errno, EAGAIN);
  close(pairs[4].recv);
  pairs[4].recv = -1;
  std::string msg = "pose";
  iovec v = {msg.data(), msg.size()};
  std::vector<SendJob> jobs;
  for (const Pair& p : pairs) jobs.push_back({p.send, &v, 1});
  pool.Run(jobs);
  for (size_t i = 0; i < pairs.size(); ++i) {
    if (i == 1) {
      EXPECT_EQ(jobs[i].error, EAGAIN);
      EXPECT_EQ(jobs[i].sent, 0u);
    } else if (i == 4) {
      EXPECT_EQ(jobs[i].error, EPIPE);
    } else {
      EXPECT_EQ(jobs[i].error, 0);
      EXPECT_EQ(ReadAll(pairs[i].recv, msg.size()), msg);
    }
  }
}

}  // namespace
}  // namespace cvbar
