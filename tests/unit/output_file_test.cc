// host/output_file.h and host/regular_file.h: a failed or killed write never costs the old
// file, no temporary file is left behind by a failure, an output over an input is refused,
// and a reader refuses what is not a regular file.
#include <dirent.h>
#include <fcntl.h>
#include <signal.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "host/output_file.h"
#include "host/regular_file.h"

namespace dtrt {
namespace {

std::string fresh_dir(const char* name) {
  const std::string d = ::testing::TempDir() + "dt_output_file_" + name + "_" + std::to_string(::getpid());
  ::mkdir(d.c_str(), 0755);
  return d;
}

std::vector<std::string> entries(const std::string& dir) {
  std::vector<std::string> names;
  if (DIR* d = ::opendir(dir.c_str())) {
    while (const dirent* e = ::readdir(d))
      if (std::string(e->d_name) != "." && std::string(e->d_name) != "..") names.push_back(e->d_name);
    ::closedir(d);
  }
  return names;
}

std::string contents(const std::string& path) {
  std::string s;
  EXPECT_TRUE(read_regular_file(path, &s).ok()) << path;
  return s;
}

void remove_all(const std::string& dir) {
  for (const std::string& n : entries(dir)) ::unlink((dir + "/" + n).c_str());
  ::rmdir(dir.c_str());
}

TEST(OutputFile, ReplacesWholeAndLeavesNoTemporary) {
  const std::string dir = fresh_dir("replace"), path = dir + "/out.bin";
  ASSERT_TRUE(write_whole_file(path, std::string("old")).ok());
  ::chmod(path.c_str(), 0600);
  ASSERT_TRUE(write_whole_file(path, std::string("new contents")).ok());
  EXPECT_EQ(contents(path), "new contents");
  EXPECT_EQ(entries(dir), std::vector<std::string>{"out.bin"});
  struct stat sb;
  ASSERT_EQ(::stat(path.c_str(), &sb), 0);
  EXPECT_EQ(sb.st_mode & 0777, 0600u) << "an existing file keeps its permission bits";
  remove_all(dir);
}

TEST(OutputFile, AFailedBodyKeepsTheOldFile) {
  const std::string dir = fresh_dir("fail"), path = dir + "/out.bin";
  ASSERT_TRUE(write_whole_file(path, std::string("old")).ok());
  const Status st = write_whole_file(path, [](int fd) {
    (void)write_all_fd(fd, "half", 4);
    errno = ENOSPC;  // as a full disk would answer the next write
    return false;
  });
  EXPECT_EQ(st.code, StatusCode::kIoError);
  EXPECT_NE(std::string(st.message).find(path), std::string::npos) << st.message;
  EXPECT_NE(std::string(st.message).find("No space left on device"), std::string::npos) << st.message;
  EXPECT_EQ(contents(path), "old");
  EXPECT_EQ(entries(dir), std::vector<std::string>{"out.bin"});
  remove_all(dir);
}

TEST(OutputFile, ErrorsNameThePathAndTheReason) {
  const Status st = write_whole_file("/nonexistent-dir/x.dtm", std::string("x"));
  EXPECT_EQ(st.code, StatusCode::kIoError);
  EXPECT_NE(std::string(st.message).find("'/nonexistent-dir/x.dtm': No such file or directory"), std::string::npos)
      << st.message;
}

// A writer killed in the middle of its write (SIGKILL: no handler, no cleanup) leaves the
// old file exactly as it was. The child writes half its body, tells the parent through a
// pipe, and waits: the kill lands mid-write without any timing.
TEST(OutputFile, SigkillDuringAWriteKeepsTheOldFile) {
  const std::string dir = fresh_dir("kill"), path = dir + "/model.dtm";
  const std::string old_bytes(100000, 'o');
  ASSERT_TRUE(write_whole_file(path, old_bytes).ok());
  int ready[2];
  ASSERT_EQ(::pipe(ready), 0);
  const pid_t child = ::fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    ::close(ready[0]);
    const std::string half(1 << 20, 'n');
    (void)write_whole_file(path, [&](int fd) {
      if (!write_all_fd(fd, half.data(), half.size())) return false;
      (void)!::write(ready[1], "w", 1);
      for (;;) ::pause();  // killed here, half written
      return true;
    });
    ::_exit(0);
  }
  ::close(ready[1]);
  char c = 0;
  ASSERT_EQ(::read(ready[0], &c, 1), 1);
  ::close(ready[0]);
  ASSERT_EQ(::kill(child, SIGKILL), 0);
  int status = 0;
  ASSERT_EQ(::waitpid(child, &status, 0), child);
  EXPECT_TRUE(WIFSIGNALED(status) && WTERMSIG(status) == SIGKILL);
  EXPECT_EQ(contents(path), old_bytes);
  // What a kill leaves: the old file, and the killed writer's hidden temporary beside it.
  for (const std::string& n : entries(dir))
    EXPECT_TRUE(n == "model.dtm" || n.rfind(".model.dtm.tmp.", 0) == 0) << n;
  remove_all(dir);
}

// A symlink planted where the temporary name would be is never followed: the temporary
// is a new file, so a write cannot land on the symlink's target.
TEST(OutputFile, NeverWritesThroughAnExistingName) {
  const std::string dir = fresh_dir("excl"), path = dir + "/out.bin", victim = dir + "/victim";
  ASSERT_TRUE(write_whole_file(victim, std::string("victim")).ok());
  ASSERT_EQ(::symlink(victim.c_str(), (dir + "/.out.bin.tmp." + std::to_string(::getpid()) + ".0").c_str()), 0);
  for (int i = 1; i < 8; ++i)
    ASSERT_EQ(::symlink(victim.c_str(), (dir + "/.out.bin.tmp." + std::to_string(::getpid()) + "." +
                                         std::to_string(i)).c_str()), 0);
  ASSERT_TRUE(write_whole_file(path, std::string("mine")).ok());
  EXPECT_EQ(contents(path), "mine");
  EXPECT_EQ(contents(victim), "victim");
  remove_all(dir);
}

// -o /dev/null must write to the device, never rename a regular file over it.
TEST(OutputFile, WritesIntoADeviceInPlace) {
  ASSERT_TRUE(write_whole_file("/dev/null", std::string("discarded")).ok());
  struct stat sb;
  ASSERT_EQ(::stat("/dev/null", &sb), 0);
  EXPECT_TRUE(S_ISCHR(sb.st_mode)) << "/dev/null is no longer a device";
  EXPECT_EQ(write_whole_file(::testing::TempDir(), std::string("x")).code, StatusCode::kIoError);
}

TEST(OutputFile, RefusesAnOutputThatIsAnInput) {
  const std::string dir = fresh_dir("same"), in = dir + "/w.safetensors";
  ASSERT_TRUE(write_whole_file(in, std::string("w")).ok());
  ASSERT_EQ(::link(in.c_str(), (dir + "/hard").c_str()), 0);
  ASSERT_EQ(::symlink(in.c_str(), (dir + "/soft").c_str()), 0);
  for (const std::string& out : {in, dir + "/./w.safetensors", dir + "/hard", dir + "/soft"}) {
    const Status st = refuse_output_over_inputs(out, {"", dir + "/other", in});
    EXPECT_EQ(st.code, StatusCode::kInvalidArgument) << out;
    EXPECT_NE(std::string(st.message).find("is the input '" + in + "'"), std::string::npos) << st.message;
  }
  EXPECT_TRUE(refuse_output_over_inputs(dir + "/new.dtm", {in}).ok());
  EXPECT_TRUE(refuse_output_over_inputs("", {in}).ok());
  EXPECT_EQ(refuse_output_over_inputs("never/made.dtm", {"never/made.dtm"}).code, StatusCode::kInvalidArgument);
  remove_all(dir);
}

TEST(RegularFile, RefusesDirectoriesAndPipes) {
  const std::string dir = fresh_dir("kinds");
  std::string s;
  Status st = read_regular_file(dir, &s);
  EXPECT_EQ(st.code, StatusCode::kIoError);
  EXPECT_NE(std::string(st.message).find("not a regular file (a directory)"), std::string::npos) << st.message;
  const std::string fifo = dir + "/fifo";
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0600), 0);
  st = read_regular_file(fifo, &s);  // must not block waiting for a writer
  EXPECT_NE(std::string(st.message).find("not a regular file (a pipe)"), std::string::npos) << st.message;
  EXPECT_NE(read_regular_file("/dev/zero", &s).code, StatusCode::kOk);
  remove_all(dir);
}

TEST(RegularFile, ReadsWholeAndBoundsTheSize) {
  const std::string dir = fresh_dir("read"), path = dir + "/f";
  ASSERT_TRUE(write_whole_file(path, std::string("0123456789")).ok());
  std::vector<uint8_t> bytes;
  ASSERT_TRUE(read_regular_file(path, &bytes).ok());
  EXPECT_EQ(bytes.size(), 10u);
  std::string s;
  const Status st = read_regular_file(path, &s, 9);
  EXPECT_NE(std::string(st.message).find("larger than 9 bytes"), std::string::npos) << st.message;
  remove_all(dir);
}

}  // namespace
}  // namespace dtrt
