// Exclusive per-output lock (base/output_lock.h).
#include "ipress/base/output_lock.h"

#include <fcntl.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <fstream>

#include "ipress/base/error.h"

namespace ipress {

namespace {

// "pid 1234 (ipress pipeline)" from a lock file's text, or "" if it holds nothing readable.
std::string holder_of(const std::string& lock_path) {
  std::ifstream f(lock_path);
  std::string line;
  std::getline(f, line);
  return line;
}

std::string process_name() {
  std::ifstream f("/proc/self/cmdline", std::ios::binary);
  std::string all((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  for (char& c : all)
    if (c == '\0') c = ' ';
  while (!all.empty() && all.back() == ' ') all.pop_back();
  return all.size() > 160 ? all.substr(0, 157) + "..." : all;
}

}  // namespace

OutputLock::OutputLock(const std::string& path, const std::string& what, bool wait) : lock_path_(path + ".lock") {
  for (;;) {
    fd_ = ::open(lock_path_.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
    if (fd_ < 0)
      throw Error(lock_path_ + ": " + what + " cannot create its lock file (" + std::strerror(errno) + ")");
    int rc;
    do {
      rc = ::flock(fd_, wait ? LOCK_EX : LOCK_EX | LOCK_NB);
    } while (rc != 0 && errno == EINTR);
    if (rc != 0) {
      const int err = errno;
      ::close(fd_);
      fd_ = -1;
      if (err == EWOULDBLOCK) {
        const std::string holder = holder_of(lock_path_);
        throw Error(path + ": another process is writing this output" + (holder.empty() ? "" : " (" + holder + ")") +
                    "; " + what + " refuses to run beside it (wait for it to end, or stop it; a killed process "
                    "releases the lock)");
      }
      throw Error(lock_path_ + ": " + what + " cannot lock (" + std::strerror(err) + ")");
    }
    // The holder before us may have removed the file between our open and our lock: then we
    // hold a lock on a file nobody else will see, so start again on the file at the path.
    struct stat held {}, now {};
    if (::fstat(fd_, &held) == 0 && ::stat(lock_path_.c_str(), &now) == 0 && held.st_dev == now.st_dev &&
        held.st_ino == now.st_ino)
      break;
    ::close(fd_);
    fd_ = -1;
  }
  // Who holds it, for the message another process gets.
  const std::string text = "pid " + std::to_string(::getpid()) + ": " + process_name() + "\n";
  if (::ftruncate(fd_, 0) == 0) {
    const ssize_t written = ::pwrite(fd_, text.data(), text.size(), 0);
    (void)written;  // the message is a courtesy; the lock is the flock
  }
}

OutputLock::~OutputLock() {
  if (fd_ < 0) return;
  ::unlink(lock_path_.c_str());  // while still held, so no one locks the file being removed
  ::close(fd_);
}

}  // namespace ipress
