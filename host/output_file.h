// Writing a whole output file so that a reader never sees half of one and a failed write
// never costs the file that was there before:
//
//   1. the bytes go to a new temporary file in the target's directory, created with
//      O_CREAT|O_EXCL|O_NOFOLLOW under a unique name (".NAME.tmp.PID.N"): never an existing
//      file, never through a planted symlink, never another writer's temporary file;
//   2. the temporary file is fsync'ed, renamed over the target, and the directory fsync'ed,
//      so that after a crash the target is either the old file or the whole new one;
//   3. on any failure (a full disk, EIO, a read-only directory) the temporary file is removed
//      and the target is left exactly as it was; the error names the path and errno's text.
//
// A process killed between 1 and 2 (SIGKILL, power loss) leaves the old target intact and
// at most one ".NAME.tmp.*" file beside it. An existing target's permission bits are kept.
// A target that exists and is not a regular file (/dev/null, a FIFO) is written in place:
// a rename would replace the device node itself.
//
// Tools also refuse an output that is one of their inputs (refuse_output_over_inputs):
// dt-quant -o w.safetensors w.safetensors would otherwise replace the checkpoint it reads.
// Host code.
#pragma once
#include <cstddef>
#include <functional>
#include <string>
#include <vector>

#include "runtime/core/status.h"

namespace dtrt {

// write(2) of all n bytes, retrying EINTR and short writes; false (errno set) on failure.
bool write_all_fd(int fd, const void* data, size_t n);

// Writes the body into fd (write_all_fd); false with errno set on failure.
using FileBodyWriter = std::function<bool(int fd)>;

// kIoError "cannot write 'PATH': REASON" when anything fails (see above).
Status write_whole_file(const std::string& path, const FileBodyWriter& body);
Status write_whole_file(const std::string& path, const void* data, size_t size);
inline Status write_whole_file(const std::string& path, const std::string& text) {
  return write_whole_file(path, text.data(), text.size());
}

// kInvalidArgument "output 'OUT' is the input 'IN'" when OUT names the same file as one of
// the inputs: the same device and inode (hard links, other spellings), or, for an output
// that does not exist yet, the same real path. Empty strings are ignored.
Status refuse_output_over_inputs(const std::string& out, const std::vector<std::string>& inputs);

}  // namespace dtrt
