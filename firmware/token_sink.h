// Where the scene tokens of each frame set go (docs/cameras.md "Sinks"). Both sinks do
// all their allocation and mapping at open(); publish() allocates nothing.
//
//   FileSink   --out FILE: one .dtt file, replaced atomically every frame set (write to
//              FILE.tmp, rename); --out-dir DIR: DIR/tokens_NNNNNN.dtt per frame set.
//   ShmRing    --shm NAME: a POSIX shared-memory ring (shm_open NAME, /dev/shm/NAME) of
//              `slots` token buffers with a seqlock per slot, for a reader in another
//              process (firmware/dt_token_reader_main.cc is one):
//
//   offset 0, 128 bytes  ShmRingHeader  (magic "DTRING\0\0", version 1, sizes, state)
//   offset 128 + i·slot_bytes, slot i:
//       64 bytes   ShmSlotHeader: seq (u64, seqlock), frame index, payload checksum
//       64 bytes   the scene-token header (encode_token_header, docs/formats.md .dtt)
//       payload    32·32·C values, then padding to a multiple of 64
//   Frame set k (k = 0, 1, …) goes to slot k mod slots. The writer stores seq = 2k + 1
//   (odd: being written), a release fence, the header and payload, then seq = 2k + 2
//   (release), then header.published = k + 1 (release). A reader loads published (p,
//   acquire), takes k = p − 1, loads the slot's seq (acquire): it must be 2k + 2; copies
//   the slot; an acquire fence; loads seq again: if it changed, the writer lapped the
//   reader during the copy and the copy is discarded. The checksum lets a test prove it.
#pragma once
#include <atomic>
#include <cstddef>
#include <cstdint>

#include "host/token_file.h"
#include "runtime/core/status.h"

namespace dtrt {

class TokenSink {
 public:
  virtual ~TokenSink() = default;
  // header.channels etc. as for a .dtt file; payload holds token_payload_bytes(header).
  // `provenance` (may be null): where the set came from; files carry it (version 3), the
  // shared-memory ring does not (its slots hold the 64-byte header).
  virtual Status publish(const TokenFileHeader& header, const void* payload,
                         const TokenProvenance* provenance = nullptr) = 0;
  virtual void close() = 0;
  virtual void describe(char* buf, size_t n) const = 0;
};

class FileSink final : public TokenSink {
 public:
  ~FileSink() override { close(); }
  // Exactly one of file / dir is non-empty. The directory must exist.
  Status open(const char* file, const char* dir);
  Status publish(const TokenFileHeader& header, const void* payload,
                 const TokenProvenance* provenance = nullptr) override;
  void close() override {}
  void describe(char* buf, size_t n) const override;
  const char* last_path() const { return last_; }

 private:
  char file_[256] = {0}, dir_[256] = {0}, last_[320] = {0};
  uint64_t written_ = 0;
};

constexpr uint32_t kShmRingVersion = 1;

struct ShmRingHeader {
  char magic[8];                    // "DTRING\0\0"
  uint32_t version;                 // 1
  uint32_t header_bytes;            // 128
  uint32_t slot_count;
  uint32_t slot_bytes;              // a multiple of 64
  uint32_t payload_bytes;           // bytes of tokens per slot
  uint32_t writer_pid;
  std::atomic<uint64_t> published;  // frame sets published so far
  std::atomic<uint32_t> state;      // 1 writing, 2 the writer has stopped
  uint32_t reserved0;
  uint8_t reserved[128 - 48];
};
static_assert(sizeof(ShmRingHeader) == 128, "ShmRingHeader is a shared-memory format");
static_assert(std::atomic<uint64_t>::is_always_lock_free, "the ring needs lock-free 64-bit atomics");

struct ShmSlotHeader {
  std::atomic<uint64_t> seq;  // seqlock: 2k + 1 while frame set k is written, 2k + 2 after
  uint64_t frame_index;       // k
  uint64_t checksum;          // fnv1a-style hash of the 64-byte token header + payload
  uint8_t reserved[64 - 24];
};
static_assert(sizeof(ShmSlotHeader) == 64, "ShmSlotHeader is a shared-memory format");

// The checksum the ring stores (64-bit words, so it costs little next to a frame).
uint64_t ring_checksum(const uint8_t* bytes, size_t n);

class ShmRingSink final : public TokenSink {
 public:
  ~ShmRingSink() override { close(); }
  // Creates the segment for payloads of payload_bytes and holds an exclusive flock on it
  // until close(): a live ring of the same name (its lock held) is refused; a stale one
  // (lock free: its writer died) is unlinked and replaced. The pages are reserved with
  // posix_fallocate first, so a full /dev/shm is an error here, not SIGBUS later.
  Status open(const char* name, uint32_t slots, size_t payload_bytes);
  Status publish(const TokenFileHeader& header, const void* payload,
                 const TokenProvenance* provenance = nullptr) override;  // provenance not carried
  void close() override;  // marks the ring stopped, unmaps, unlinks the name
  void describe(char* buf, size_t n) const override;

 private:
  Status create_locked_segment(int* fd);
  void init_segment();

  char name_[128] = {0};
  int lock_fd_ = -1;
  uint8_t* base_ = nullptr;
  size_t bytes_ = 0;
  uint32_t slots_ = 0, slot_bytes_ = 0;
  size_t payload_bytes_ = 0;
  uint64_t next_ = 0;
};

// The consumer's side, for the reader example and the tests. The ring's sizes are copied
// out of the segment once, at open, and validated; every slot read after that is checked
// against them (its frame index, its token header's payload size), never against sizes
// read again from shared memory that another process may change.
class ShmRingReader {
 public:
  ~ShmRingReader() { close(); }
  Status open(const char* name);
  // The same checks on a segment already in memory (the fuzz target; not owned).
  Status attach(const uint8_t* base, size_t bytes);
  void close();
  // The newest frame set if it is newer than *last_index (or any, when *last_index is
  // UINT64_MAX): header + payload copied into out (≥ 64 + payload_bytes() bytes).
  // Returns kOk with *got = true on a consistent copy; *got = false when nothing new.
  Status read_latest(uint64_t* last_index, uint8_t* out, size_t out_bytes, bool* got, uint64_t* torn_retries);
  size_t payload_bytes() const { return payload_bytes_; }
  bool writer_stopped() const { return hdr_ && hdr_->state.load(std::memory_order_acquire) == 2; }
  uint64_t published() const { return hdr_ ? hdr_->published.load(std::memory_order_acquire) : 0; }

 private:
  Status check_copy(uint64_t k, uint64_t frame_index, const uint8_t* out) const;

  const uint8_t* base_ = nullptr;
  size_t bytes_ = 0;
  bool mapped_ = false;
  const ShmRingHeader* hdr_ = nullptr;  // only its atomics (published, state) are read live
  uint32_t slots_ = 0, slot_bytes_ = 0, payload_bytes_ = 0;
};

}  // namespace dtrt
