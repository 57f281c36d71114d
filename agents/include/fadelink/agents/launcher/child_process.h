// Child processes for the launchers (`fadelink demo`, `fadelink bench all`): fork + exec with
// stdout into a non-blocking pipe read line by line, stderr into a log file, reaping with the
// child's CPU time and peak memory (wait4), and a run-to-completion helper with a timeout.
// POSIX only; no CLI code, so any launcher may link it.
#pragma once

#include <sys/types.h>

#include <atomic>
#include <functional>
#include <string>
#include <vector>

#include "fadelink/core/status.h"

namespace fadelink::agents {

struct ChildOptions {
  std::string stderr_path;      // empty: /dev/null (unless inherit_stderr)
  bool inherit_stderr = false;  // stderr stays the launcher's; stderr_path is ignored
  bool append_stderr = true;    // false: the log is truncated at start
  bool own_group = false;       // the child leads a process group; signals reach its helpers
  bool ignore_sigint = false;   // Ctrl-C reaches the launcher only, which stops the children
  bool stdin_null = false;      // stdin from /dev/null instead of the launcher's
};

// How a reaped child ended.
struct ChildExit {
  int exit_code = -1;  // -1 when killed by a signal
  int signal = 0;
  double cpu_s = 0;  // user + system CPU, every thread
  long max_rss_kb = 0;
};

// A started child. Move-only in spirit: copies share the pid and descriptor; one owner closes.
struct ChildHandle {
  pid_t pid = -1;
  int stdout_fd = -1;  // read end of its stdout, non-blocking
};

// Starts argv[0] with argv. Returns kUnavailable when the pipe or fork fails; an exec failure
// shows as exit code 127 (with a line in the stderr log).
Status StartChild(const std::vector<std::string>& argv, const ChildOptions& options,
                  ChildHandle* child);

// Reads what the child printed so far; complete lines go to on_line, the rest stays in
// *buffer. Returns false once the pipe is at end of file (or failed).
bool ReadChildLines(int fd, std::string* buffer,
                    const std::function<void(const std::string&)>& on_line);

// Reads the child's stdout to end of file (blocking), every line to on_line, an unfinished
// last line too.
void ReadChildToEnd(int fd, const std::function<void(const std::string&)>& on_line);

// Sends sig to the child (to its whole group when it leads one).
void SignalChild(const ChildHandle& child, int sig, bool group);

// Reaps the child: true and *exit filled once it has ended; with block, waits for it.
bool ReapChild(pid_t pid, bool block, ChildExit* exit);

struct ChildRunResult {
  ChildExit exit;
  bool timed_out = false;
  bool interrupted = false;
  bool spawn_failed = false;  // no fork, or exec failed (exit 127 within a second)
  double seconds = 0;
};

// Runs argv to its end in its own process group: stdout lines to on_line, on_tick(elapsed s)
// about every 200 ms. Past timeout_s or once *interrupted is set: SIGTERM to the group, SIGKILL
// 3 s later. The remains of an unfinished last line reach on_line too.
ChildRunResult RunChild(const std::vector<std::string>& argv, const ChildOptions& options,
                        double timeout_s, const std::atomic<bool>* interrupted,
                        const std::function<void(const std::string&)>& on_line,
                        const std::function<void(double)>& on_tick);

}  // namespace fadelink::agents
