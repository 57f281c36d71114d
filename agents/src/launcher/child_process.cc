#include "fadelink/agents/launcher/child_process.h"

#include <fcntl.h>
#include <poll.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <cstring>

namespace fadelink::agents {
namespace {

using Clock = std::chrono::steady_clock;

double Seconds(Clock::time_point since) {
  return std::chrono::duration<double>(Clock::now() - since).count();
}

// In the forked child: redirect, then exec; never returns.
[[noreturn]] void ExecChild(const std::vector<std::string>& argv, const ChildOptions& options,
                            int out_fd) {
  if (options.own_group) setpgid(0, 0);
  dup2(out_fd, STDOUT_FILENO);
  const int err =
      options.inherit_stderr ? -1
      : options.stderr_path.empty()
          ? open("/dev/null", O_WRONLY)
          : open(options.stderr_path.c_str(),
                 O_WRONLY | O_CREAT | (options.append_stderr ? O_APPEND : O_TRUNC), 0644);
  if (err >= 0) dup2(err, STDERR_FILENO);
  if (options.stdin_null) {
    const int in = open("/dev/null", O_RDONLY);
    if (in >= 0) dup2(in, STDIN_FILENO);
  }
  if (options.ignore_sigint) signal(SIGINT, SIG_IGN);
  std::vector<char*> args;
  for (const std::string& a : argv) args.push_back(const_cast<char*>(a.c_str()));
  args.push_back(nullptr);
  execv(args[0], args.data());
  std::fprintf(stderr, "exec %s failed: %s\n", args[0], std::strerror(errno));
  _exit(127);
}

}  // namespace

Status StartChild(const std::vector<std::string>& argv, const ChildOptions& options,
                  ChildHandle* child) {
  if (argv.empty()) return Status(StatusCode::kInvalidArgument, "child process: empty argv");
  int fds[2];
  // O_CLOEXEC: a sibling started later does not hold this pipe open.
  if (pipe2(fds, O_CLOEXEC) != 0)
    return Status(StatusCode::kUnavailable,
                  "child process: pipe failed: " + std::string(std::strerror(errno)));
  std::fflush(nullptr);
  const pid_t pid = fork();
  if (pid == 0) ExecChild(argv, options, fds[1]);
  close(fds[1]);
  if (pid < 0) {
    close(fds[0]);
    return Status(StatusCode::kUnavailable,
                  "child process: fork failed: " + std::string(std::strerror(errno)));
  }
  if (options.own_group) setpgid(pid, pid);  // also here, so the group exists before any kill
  fcntl(fds[0], F_SETFL, fcntl(fds[0], F_GETFL) | O_NONBLOCK);
  child->pid = pid;
  child->stdout_fd = fds[0];
  return OkStatus();
}

bool ReadChildLines(int fd, std::string* buffer,
                    const std::function<void(const std::string&)>& on_line) {
  char chunk[65536];
  bool open_pipe = true;
  while (true) {
    const ssize_t n = read(fd, chunk, sizeof(chunk));
    if (n > 0) {
      buffer->append(chunk, static_cast<size_t>(n));
      continue;
    }
    if (n == 0 || (errno != EAGAIN && errno != EWOULDBLOCK && errno != EINTR)) open_pipe = false;
    if (n < 0 && errno == EINTR) continue;
    break;
  }
  size_t pos;
  while ((pos = buffer->find('\n')) != std::string::npos) {
    on_line(buffer->substr(0, pos));
    buffer->erase(0, pos + 1);
  }
  return open_pipe;
}

void ReadChildToEnd(int fd, const std::function<void(const std::string&)>& on_line) {
  std::string buffer;
  while (true) {
    pollfd pfd{fd, POLLIN, 0};
    if (poll(&pfd, 1, -1) < 0 && errno != EINTR) break;
    if (!ReadChildLines(fd, &buffer, on_line)) break;
  }
  if (!buffer.empty()) on_line(buffer);
}

void SignalChild(const ChildHandle& child, int sig, bool group) {
  if (child.pid > 0) kill(group ? -child.pid : child.pid, sig);
}

bool ReapChild(pid_t pid, bool block, ChildExit* exit) {
  int status = 0;
  rusage ru{};
  if (wait4(pid, &status, block ? 0 : WNOHANG, &ru) != pid) return false;
  exit->exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  exit->signal = WIFSIGNALED(status) ? WTERMSIG(status) : 0;
  exit->cpu_s = ru.ru_utime.tv_sec + ru.ru_utime.tv_usec * 1e-6 + ru.ru_stime.tv_sec +
                ru.ru_stime.tv_usec * 1e-6;
  exit->max_rss_kb = ru.ru_maxrss;
  return true;
}

ChildRunResult RunChild(const std::vector<std::string>& argv, const ChildOptions& options,
                        double timeout_s, const std::atomic<bool>* interrupted,
                        const std::function<void(const std::string&)>& on_line,
                        const std::function<void(double)>& on_tick) {
  ChildRunResult result;
  const auto start = Clock::now();
  ChildOptions opts = options;
  opts.own_group = true;
  ChildHandle child;
  if (!StartChild(argv, opts, &child).ok()) {
    result.spawn_failed = true;
    return result;
  }
  std::string buffer;
  bool killed = false;
  Clock::time_point term_sent{};
  while (true) {
    pollfd pfd{child.stdout_fd, POLLIN, 0};
    if (poll(&pfd, 1, 200) > 0 && !ReadChildLines(child.stdout_fd, &buffer, on_line)) break;
    const double elapsed = Seconds(start);
    if (on_tick) on_tick(elapsed);
    const bool stop = interrupted != nullptr && interrupted->load();
    if (!killed && (elapsed > timeout_s || stop)) {
      result.timed_out = !stop;
      result.interrupted = stop;
      SignalChild(child, SIGTERM, true);
      killed = true;
      term_sent = Clock::now();
    }
    if (killed && Seconds(term_sent) > 3.0) {
      SignalChild(child, SIGKILL, true);
      break;  // a grandchild may still hold the pipe; stop reading
    }
  }
  if (!buffer.empty()) on_line(buffer);
  close(child.stdout_fd);
  ReapChild(child.pid, true, &result.exit);
  if (killed) SignalChild(child, SIGKILL, true);  // leftovers of the group
  if (result.exit.exit_code == 127 && Seconds(start) < 1.0) result.spawn_failed = true;
  result.seconds = Seconds(start);
  return result;
}

}  // namespace fadelink::agents
