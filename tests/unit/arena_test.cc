// The caller-supplied arena (runtime/core/arena.h): alignment, the two ends, and
// bytes_needed's promise that it is enough whatever the alignment of the base.
#include "runtime/core/arena.h"

#include <gtest/gtest.h>

#include <cstdint>
#include <string>
#include <vector>

namespace dtrt {
namespace {

// A buffer whose byte `pad` is 64-aligned, so that base = aligned() + m has misalignment m.
struct Storage {
  std::vector<uint8_t> bytes;
  explicit Storage(size_t n) : bytes(n + 128) {}
  uint8_t* aligned() {
    const uintptr_t p = reinterpret_cast<uintptr_t>(bytes.data());
    return bytes.data() + (64 - p % 64) % 64;
  }
};

uintptr_t addr(const void* p) { return reinterpret_cast<uintptr_t>(p); }

TEST(Arena, MisalignedBaseGivesAlignedPlannedBase) {
  Storage s(8192);
  for (size_t m = 0; m < 64; ++m) {
    uint8_t* base = s.aligned() + m;
    Arena a;
    a.reset(base, 4096);
    ASSERT_NE(a.planned_base(), nullptr) << "m " << m;
    EXPECT_EQ(addr(a.planned_base()) % 64, 0u) << "m " << m;
    // The first aligned byte at or after base.
    EXPECT_EQ(a.planned_base() - base, static_cast<ptrdiff_t>((64 - m) % 64)) << "m " << m;
    // Capacity: from there to the last aligned byte not past base + 4096.
    const size_t expect = m == 0 ? 4096 : 4096 - 64;
    EXPECT_EQ(a.capacity(), expect) << "m " << m;
    EXPECT_EQ(a.planned_bytes(), 0u);
    EXPECT_EQ(a.persistent_bytes(), 0u);
  }
}

TEST(Arena, PersistentAllocationsComeFromTheTailAligned) {
  Storage s(8192);
  uint8_t* base = s.aligned() + 5;  // misaligned on purpose
  Arena a;
  a.reset(base, 6400 + 64);
  const size_t cap = a.capacity();
  ASSERT_EQ(cap, 6400u);
  uint8_t* end = a.planned_base() + cap;
  ASSERT_TRUE(a.reserve_planned(640));
  EXPECT_EQ(a.planned_bytes(), 640u);

  uint8_t* p1 = static_cast<uint8_t*>(a.alloc_persistent(1));
  ASSERT_NE(p1, nullptr);
  EXPECT_EQ(p1, end - 64);
  uint8_t* p2 = static_cast<uint8_t*>(a.alloc_persistent(100));
  ASSERT_NE(p2, nullptr);
  EXPECT_EQ(p2, end - 64 - 128);
  uint8_t* p3 = static_cast<uint8_t*>(a.alloc_persistent(64));
  ASSERT_NE(p3, nullptr);
  EXPECT_EQ(p3, end - 256);
  for (const uint8_t* p : {p1, p2, p3}) EXPECT_EQ(addr(p) % 64, 0u);
  EXPECT_EQ(a.persistent_bytes(), 256u);

  // What is left between the planned region and the tail.
  const size_t left = cap - 640 - 256;  // 5504
  EXPECT_EQ(a.alloc_persistent(left + 1), nullptr) << "would cross into the planned region";
  EXPECT_EQ(a.persistent_bytes(), 256u) << "a failed allocation must not move the tail";
  uint8_t* p4 = static_cast<uint8_t*>(a.alloc_persistent(left - 63));  // rounds up to exactly `left`
  ASSERT_NE(p4, nullptr);
  EXPECT_EQ(p4, a.planned_base() + 640) << "the last allocation ends right at the planned region";
  EXPECT_EQ(a.alloc_persistent(1), nullptr);
  EXPECT_EQ(a.persistent_bytes(), cap - 640);
  EXPECT_TRUE(a.contains(a.planned_base(), cap));
  EXPECT_FALSE(a.contains(a.planned_base(), cap + 1));
  EXPECT_TRUE(a.contains(p4, left));
  EXPECT_FALSE(a.contains(base - 1 + (64 - 5), 1)) << "byte before the aligned start";
}

TEST(Arena, ReservePlannedFailsWhenTooBig) {
  Storage s(8192);
  Arena a;
  a.reset(s.aligned(), 4096);
  EXPECT_FALSE(a.reserve_planned(4097));
  EXPECT_EQ(a.planned_bytes(), 0u);
  EXPECT_TRUE(a.reserve_planned(4096));
  EXPECT_EQ(a.planned_bytes(), 4096u);
  EXPECT_EQ(a.alloc_persistent(1), nullptr) << "no room left for the tail";

  // Persistent first, then the planned region must fit in what is left.
  a.reset(s.aligned(), 4096);
  ASSERT_NE(a.alloc_persistent(1000), nullptr);  // 1024
  EXPECT_FALSE(a.reserve_planned(3072 + 1));
  EXPECT_TRUE(a.reserve_planned(3072));
  EXPECT_EQ(a.planned_bytes(), 3072u);
  // A planned size that is not a multiple of 64 is rounded up.
  a.reset(s.aligned(), 4096);
  ASSERT_NE(a.alloc_persistent(64), nullptr);
  EXPECT_FALSE(a.reserve_planned(4096 - 64 + 1)) << "4033 rounds up to 4096, which no longer fits";
  EXPECT_TRUE(a.reserve_planned(4096 - 64 - 63));
  EXPECT_EQ(a.planned_bytes(), 4096u - 64);
}

TEST(Arena, TooSmallOrNullArena) {
  Storage s(256);
  Arena a;
  a.reset(s.aligned() + 1, 64);  // no aligned 64-byte block inside
  EXPECT_EQ(a.capacity(), 0u);
  EXPECT_EQ(a.alloc_persistent(1), nullptr);
  EXPECT_FALSE(a.reserve_planned(1));
  a.reset(nullptr, 1 << 20);
  EXPECT_EQ(a.capacity(), 0u);
  EXPECT_EQ(a.alloc_persistent(64), nullptr);
  EXPECT_FALSE(a.reserve_planned(64));
}

// Fits a (planned, persistent) pair into bytes_needed(planned, persistent) bytes at every
// base misalignment, in the order the tokenizer uses (persistent first, then planned) and
// in the other order. Returns "" or the first failure.
std::string check_bytes_needed(size_t planned, size_t persistent) {
  Storage s(planned + persistent + 4096);
  const size_t n = Arena::bytes_needed(planned, persistent);
  for (size_t m = 0; m < 64; ++m) {
    uint8_t* base = s.aligned() + m;
    for (int order = 0; order < 2; ++order) {
      Arena a;
      a.reset(base, n);
      void* p = nullptr;
      bool ok = false;
      if (order == 0) {
        p = a.alloc_persistent(persistent);
        ok = p != nullptr && a.reserve_planned(planned);
      } else {
        ok = a.reserve_planned(planned);
        p = ok ? a.alloc_persistent(persistent) : nullptr;
        ok = ok && p != nullptr;
      }
      const std::string what = "planned " + std::to_string(planned) + ", persistent " + std::to_string(persistent) +
                               ", base misalignment " + std::to_string(m) + ", bytes_needed " + std::to_string(n) +
                               (order == 0 ? " (persistent first)" : " (planned first)");
      if (!ok) return what + ": does not fit (capacity " + std::to_string(a.capacity()) + ")";
      // Everything inside [base, base + n), the two parts disjoint.
      const uint8_t* pp = static_cast<const uint8_t*>(p);
      if (a.planned_base() < base || a.planned_base() + planned > base + n || pp < base ||
          pp + persistent > base + n)
        return what + ": outside the caller's bytes";
      if (persistent > 0 && planned > 0 && pp < a.planned_base() + planned) return what + ": regions overlap";
    }
  }
  return "";
}

TEST(Arena, BytesNeededIsEnoughForAnyMisalignmentAlignedSizes) {
  // Sizes as the tokenizer passes them: persistent is a sum of 64-rounded blocks.
  for (size_t planned : {size_t{0}, size_t{1}, size_t{64}, size_t{1000}, size_t{4103}, size_t{1} << 20})
    for (size_t persistent : {size_t{0}, size_t{64}, size_t{640}, size_t{65536}}) {
      if (planned == 0 && persistent == 0) continue;
      EXPECT_EQ(check_bytes_needed(planned, persistent), "");
    }
}

TEST(Arena, BytesNeededIsEnoughForAnyMisalignmentAnySizes) {
  // The header promises it "whatever the alignment of its base"; alloc_persistent rounds
  // the persistent size up to 64, so bytes_needed must account for that rounding too.
  for (size_t planned : {size_t{0}, size_t{64}, size_t{1000}})
    for (size_t persistent : {size_t{1}, size_t{63}, size_t{100}, size_t{6401}})
      EXPECT_EQ(check_bytes_needed(planned, persistent), "");
}

TEST(Arena, BytesNeededIsTight) {
  // One byte less than bytes_needed fails for at least one misalignment (the slack is
  // not wasted), for aligned sizes.
  const size_t planned = 4096, persistent = 640;
  Storage s(planned + persistent + 4096);
  const size_t n = Arena::bytes_needed(planned, persistent) - 1;
  bool some_failed = false;
  for (size_t m = 0; m < 64; ++m) {
    Arena a;
    a.reset(s.aligned() + m, n);
    const bool ok = a.alloc_persistent(persistent) != nullptr && a.reserve_planned(planned);
    some_failed = some_failed || !ok;
  }
  EXPECT_TRUE(some_failed);
  EXPECT_EQ(Arena::bytes_needed(4096, 640), 4096u + 640 + 63);
  EXPECT_EQ(Arena::bytes_needed(1, 64), 64u + 64 + 63);
}

}  // namespace
}  // namespace dtrt
