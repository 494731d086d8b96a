// base/output_lock.h: a second writer of one output is refused with the holder's pid, a finished
// holder removes its lock file, a killed holder's lock is released, and a lock file that cannot be
// created is named in the error.
#include "ipress/base/output_lock.h"

#include <fcntl.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/file.h>
#include <sys/wait.h>
#include <unistd.h>

#include <filesystem>
#include <string>

#include "ipress/base/error.h"
#include "support/temp_dir.h"

using namespace ipress;

TEST(OutputLock, ASecondWriterIsRefusedWithTheHoldersPid) {
  ipress::testing::TempDir dir;
  const std::string out = dir.file("policy.safetensors");
  {
    const OutputLock first(out, "train-policy");
    EXPECT_TRUE(std::filesystem::exists(out + ".lock"));
    try {
      const OutputLock second(out, "train-policy");
      FAIL() << "a second lock on the same output was granted";
    } catch (const Error& e) {
      const std::string m = e.what();
      EXPECT_NE(m.find(out + ": another process is writing this output"), std::string::npos) << m;
      EXPECT_NE(m.find("pid " + std::to_string(::getpid())), std::string::npos) << m;
      EXPECT_NE(m.find("train-policy refuses"), std::string::npos) << m;
    }
    const OutputLock other(dir.file("eval.h5"), "evaluate");  // locks are per output
  }
  EXPECT_FALSE(std::filesystem::exists(out + ".lock"));  // a finished holder cleans up
  const OutputLock again(out, "train-policy");
}

TEST(OutputLock, AKilledHoldersLockIsReleased) {
  ipress::testing::TempDir dir;
  const std::string out = dir.file("demos.h5");
  int ready[2];
  ASSERT_EQ(::pipe(ready), 0);
  const pid_t child = ::fork();
  ASSERT_GE(child, 0);
  if (child == 0) {  // only async-signal-safe calls here: hold the lock as OutputLock does, wait
    const int fd = ::open((out + ".lock").c_str(), O_RDWR | O_CREAT, 0644);
    if (fd < 0 || ::flock(fd, LOCK_EX | LOCK_NB) != 0) ::_exit(1);
    const char c = 'x';
    if (::write(ready[1], &c, 1) != 1) ::_exit(1);
    for (;;) ::pause();
  }
  char c = 0;
  ASSERT_EQ(::read(ready[0], &c, 1), 1);
  EXPECT_THROW(OutputLock(out, "collect"), Error);  // held by the child
  ::kill(child, SIGKILL);
  int status = 0;
  ASSERT_EQ(::waitpid(child, &status, 0), child);
  EXPECT_TRUE(std::filesystem::exists(out + ".lock"));  // left behind by the kill
  const OutputLock after(out, "collect");               // and no longer blocking
  ::close(ready[0]);
  ::close(ready[1]);
}

TEST(OutputLock, AWaitingLockIsGrantedWhenTheHolderFinishes) {
  ipress::testing::TempDir dir;
  const std::string out = dir.file("features.h5");
  int ready[2];
  ASSERT_EQ(::pipe(ready), 0);
  const pid_t child = ::fork();
  ASSERT_GE(child, 0);
  if (child == 0) {  // hold the lock for 300 ms, then exit (the kernel releases it)
    const int fd = ::open((out + ".lock").c_str(), O_RDWR | O_CREAT, 0644);
    if (fd < 0 || ::flock(fd, LOCK_EX | LOCK_NB) != 0) ::_exit(1);
    const char c = 'x';
    if (::write(ready[1], &c, 1) != 1) ::_exit(1);
    ::usleep(300000);
    ::_exit(0);
  }
  char c = 0;
  ASSERT_EQ(::read(ready[0], &c, 1), 1);
  EXPECT_THROW(OutputLock(out, "features"), Error);  // without waiting: refused
  { const OutputLock waited(out, "features", /*wait=*/true); }  // blocks until the child exits
  int status = 0;
  ASSERT_EQ(::waitpid(child, &status, 0), child);
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0);  // it held the lock as intended
  ::close(ready[0]);
  ::close(ready[1]);
}

TEST(OutputLock, AnUncreatableLockFileIsNamed) {
  ipress::testing::TempDir dir;
  const std::string out = dir.file("no/such/dir/eval.h5");
  try {
    const OutputLock l(out, "evaluate");
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(out + ".lock: evaluate cannot create its lock file"), std::string::npos) << e.what();
  }
}
