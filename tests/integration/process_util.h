// Helpers for tests that run the built binaries as separate processes.
#pragma once

#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <signal.h>
#include <spawn.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <thread>
#include <vector>

extern char** environ;

namespace cvbar::testing_util {

inline std::string BinDir() {
  const char* d = std::getenv("CVBAR_BIN_DIR");
  return d ? d : "build/bin";
}

struct CommandResult {
  int exit_code = -1;
  std::string out;  // stdout and stderr together
};

// Runs a shell command line, capturing its output.
inline CommandResult RunCommand(const std::string& command) {
  CommandResult r;
  FILE* p = popen((command + " 2>&1").c_str(), "r");
  if (!p) return r;
  std::array<char, 4096> buf;
  size_t n;
  while ((n = fread(buf.data(), 1, buf.size(), p)) > 0) r.out.append(buf.data(), n);
  const int status = pclose(p);
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return r;
}

// A free TCP port on 127.0.0.1 (bound and released; a race is unlikely).
inline int FreePort() {
  int fd = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  a.sin_port = 0;
  bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a);
  socklen_t len = sizeof a;
  getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len);
  close(fd);
  return ntohs(a.sin_port);
}

// A child process, terminated (SIGTERM, then SIGKILL) when destroyed.
class Child {
 public:
  explicit Child(const std::vector<std::string>& argv, const std::string& log_path) {
    std::vector<char*> args;
    for (const auto& a : argv) args.push_back(const_cast<char*>(a.c_str()));
    args.push_back(nullptr);
    posix_spawn_file_actions_t fa;
    posix_spawn_file_actions_init(&fa);
    posix_spawn_file_actions_addopen(&fa, 1, log_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    posix_spawn_file_actions_adddup2(&fa, 1, 2);
    if (posix_spawn(&pid_, args[0], &fa, nullptr, args.data(), environ) != 0) pid_ = -1;
    posix_spawn_file_actions_destroy(&fa);
  }
  ~Child() { Stop(); }
  bool running() {
    if (pid_ <= 0) return false;
    int status;
    if (waitpid(pid_, &status, WNOHANG) == pid_) {
      exit_code_ = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
      pid_ = -1;
      return false;
    }
    return true;
  }
  // Waits up to `seconds` for the child to exit by itself; true if it did.
  bool WaitExit(double seconds) {
    for (int i = 0; i < seconds * 20 && running(); ++i)
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    return !running();
  }
  int exit_code() const { return exit_code_; }
  // SIGKILL, as a crash would end it; returns -9.
  int Kill() {
    if (pid_ > 0) {
      kill(pid_, SIGKILL);
      int status;
      waitpid(pid_, &status, 0);
      pid_ = -1;
      exit_code_ = -9;
    }
    return exit_code_;
  }
  // SIGTERM and wait (up to 10 s, then SIGKILL); returns the exit code.
  int Stop() {
    if (pid_ > 0) {
      kill(pid_, SIGTERM);
      if (!WaitExit(10)) return Kill();
    }
    return exit_code_;
  }

 private:
  pid_t pid_ = -1;
  int exit_code_ = -1;
};

// Numbers of a JSON array following "key":[ in a line of JSON.
inline std::vector<double> JsonArray(const std::string& json, const std::string& key,
                                     size_t from = 0) {
  std::vector<double> v;
  size_t at = json.find("\"" + key + "\":[", from);
  if (at == std::string::npos) return v;
  at = json.find('[', at) + 1;
  const size_t end = json.find(']', at);
  std::string body = json.substr(at, end - at);
  char* p = body.data();
  while (*p) {
    char* next;
    double d = std::strtod(p, &next);
    if (next == p) break;
    v.push_back(d);
    p = next;
    while (*p == ',' || *p == ' ') ++p;
  }
  return v;
}

inline long long JsonInt(const std::string& json, const std::string& key, size_t from = 0) {
  size_t at = json.find("\"" + key + "\":", from);
  if (at == std::string::npos) return -1;
  return std::atoll(json.c_str() + at + key.size() + 3);
}

}  // namespace cvbar::testing_util
