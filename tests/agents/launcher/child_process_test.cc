// The launchers' child processes: lines, the stderr log, exit status, timeouts and reaping.
#include "fadelink/agents/launcher/child_process.h"

#include <poll.h>
#include <unistd.h>

#include <atomic>
#include <catch2/catch.hpp>
#include <csignal>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

namespace fadelink::agents {
namespace {

namespace fs = std::filesystem;

std::string TempPath(const std::string& name) {
  return (fs::temp_directory_path() / ("fadelink_child_" + std::to_string(getpid()) + "_" + name))
      .string();
}

std::string ReadText(const std::string& path) {
  std::ifstream f(path);
  std::ostringstream s;
  s << f.rdbuf();
  return s.str();
}

TEST_CASE("child process: stdout by line, stderr to the log, exit code", "[agents][launcher]") {
  const std::string log = TempPath("log");
  fs::remove(log);
  ChildOptions options;
  options.stderr_path = log;
  std::vector<std::string> lines;
  const ChildRunResult r = RunChild(
      {"/bin/sh", "-c", "echo one; echo two; echo oops >&2; printf tail; exit 3"}, options, 10.0,
      nullptr, [&](const std::string& l) { lines.push_back(l); }, nullptr);
  CHECK_FALSE(r.spawn_failed);
  CHECK_FALSE(r.timed_out);
  CHECK_FALSE(r.interrupted);
  CHECK(r.exit.exit_code == 3);
  CHECK(r.exit.signal == 0);
  CHECK(lines == std::vector<std::string>{"one", "two", "tail"});
  CHECK(ReadText(log) == "oops\n");
  fs::remove(log);
}

TEST_CASE("child process: a timeout stops the child's whole group", "[agents][launcher]") {
  std::vector<std::string> lines;
  int ticks = 0;
  const ChildRunResult r = RunChild(
      {"/bin/sh", "-c", "sleep 30 & echo started; wait"}, ChildOptions{}, 2.0, nullptr,
      [&](const std::string& l) { lines.push_back(l); }, [&](double) { ++ticks; });
  CHECK(r.timed_out);
  CHECK_FALSE(r.interrupted);
  CHECK(r.exit.exit_code == -1);
  CHECK(r.exit.signal == SIGTERM);
  CHECK(r.seconds < 10.0);
  CHECK(ticks > 0);
  CHECK(lines == std::vector<std::string>{"started"});
}

TEST_CASE("child process: the interrupt flag stops it like a timeout", "[agents][launcher]") {
  std::atomic<bool> interrupted{true};
  const ChildRunResult r = RunChild(
      {"/bin/sleep", "30"}, ChildOptions{}, 60.0, &interrupted, [](const std::string&) {}, nullptr);
  CHECK(r.interrupted);
  CHECK_FALSE(r.timed_out);
  CHECK(r.exit.signal == SIGTERM);
}

TEST_CASE("child process: a binary that cannot be executed", "[agents][launcher]") {
  const ChildRunResult r = RunChild(
      {"/nonexistent/fadelink"}, ChildOptions{}, 10.0, nullptr, [](const std::string&) {}, nullptr);
  CHECK(r.spawn_failed);
  CHECK(r.exit.exit_code == 127);
}

TEST_CASE("child process: started, read without blocking, signalled and reaped",
          "[agents][launcher]") {
  const std::string log = TempPath("trunc");
  std::ofstream(log) << "old life\n";
  ChildOptions options;
  options.stderr_path = log;
  options.append_stderr = false;
  ChildHandle child;
  REQUIRE(StartChild({"/bin/sh", "-c", "echo new >&2; echo ready; exec sleep 30"}, options, &child)
              .ok());
  std::string buffer;
  std::vector<std::string> lines;
  // Non-blocking: an empty read returns at once with the pipe still open. (stderr is written
  // before "ready", so the log holds it once the line is read.)
  for (int i = 0; i < 100 && lines.empty(); ++i) {
    pollfd pfd{child.stdout_fd, POLLIN, 0};
    poll(&pfd, 1, 100);
    CHECK(ReadChildLines(child.stdout_fd, &buffer,
                         [&](const std::string& l) { lines.push_back(l); }));
  }
  CHECK(lines == std::vector<std::string>{"ready"});
  ChildExit exit;
  CHECK_FALSE(ReapChild(child.pid, false, &exit));
  SignalChild(child, SIGKILL, false);
  REQUIRE(ReapChild(child.pid, true, &exit));
  CHECK(exit.signal == SIGKILL);
  CHECK(exit.exit_code == -1);
  CHECK(exit.max_rss_kb > 0);
  // At end of file once the child is gone.
  CHECK_FALSE(ReadChildLines(child.stdout_fd, &buffer, [](const std::string&) {}));
  close(child.stdout_fd);
  CHECK(ReadText(log) == "new\n");
  fs::remove(log);
}

TEST_CASE("child process: read to the end, then reaped", "[agents][launcher]") {
  ChildOptions options;
  options.inherit_stderr = true;
  ChildHandle child;
  REQUIRE(StartChild({"/bin/sh", "-c", "echo a; sleep 0.2; printf b"}, options, &child).ok());
  std::vector<std::string> lines;
  ReadChildToEnd(child.stdout_fd, [&](const std::string& l) { lines.push_back(l); });
  close(child.stdout_fd);
  CHECK(lines == std::vector<std::string>{"a", "b"});
  ChildExit exit;
  REQUIRE(ReapChild(child.pid, true, &exit));
  CHECK(exit.exit_code == 0);
  CHECK(exit.signal == 0);
}

}  // namespace
}  // namespace fadelink::agents
