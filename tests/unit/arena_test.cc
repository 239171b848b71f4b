// The caller-supplied arena (runtime/core/arena.h): alignment, the two ends, and
// bytes_needed's promise that it is enough whatever the alignment of the base.
// The tests check the contract of the header, not a particular layout (guard bytes
// between the regions, if any, are the arena's business).
#include "runtime/core/arena.h"

#include <gtest/gtest.h>

#include <cstdint>
#include <string>
#include <vector>

namespace dtrt {
namespace {

// A buffer whose aligned() byte is 64-aligned, so that base = aligned() + m has misalignment m.
struct Storage {
  std::vector<uint8_t> bytes;
  explicit Storage(size_t n) : bytes(n + 128) {}
  uint8_t* aligned() {
    const uintptr_t p = reinterpret_cast<uintptr_t>(bytes.data());
    return bytes.data() + (64 - p % 64) % 64;
  }
};

uintptr_t addr(const void* p) { return reinterpret_cast<uintptr_t>(p); }

// The largest planned size (a multiple of 64) reserve_planned accepts right now. Leaves
// the arena with that size reserved.
size_t max_planned(Arena* a) {
  size_t lo = 0, hi = a->capacity() / 64 + 1;  // in 64-byte units: lo fits, hi does not
  if (!a->reserve_planned(0)) return SIZE_MAX;
  while (hi - lo > 1) {
    const size_t mid = (lo + hi) / 2;
    if (a->reserve_planned(mid * 64)) lo = mid;
    else hi = mid;
  }
  EXPECT_TRUE(a->reserve_planned(lo * 64));
  return lo * 64;
}

TEST(Arena, MisalignedBaseGivesAlignedPlannedBase) {
  Storage s(8192);
  size_t cap_misaligned = 0;
  for (size_t m = 0; m < 64; ++m) {
    uint8_t* base = s.aligned() + m;
    Arena a;
    a.reset(base, 4096);
    ASSERT_NE(a.planned_base(), nullptr) << "m " << m;
    EXPECT_EQ(addr(a.planned_base()) % 64, 0u) << "m " << m;
    EXPECT_GE(a.planned_base(), base) << "m " << m;
    EXPECT_LE(a.planned_base() + a.capacity(), base + 4096) << "m " << m;
    EXPECT_EQ(a.capacity() % 64, 0u) << "m " << m;
    EXPECT_GE(a.capacity(), 4096u - 4 * 64) << "m " << m << ": the arena keeps too much for itself";
    EXPECT_EQ(a.planned_bytes(), 0u);
    EXPECT_EQ(a.persistent_bytes(), 0u);
    if (m == 1) cap_misaligned = a.capacity();
    // Every misaligned base loses the same one alignment unit.
    if (m > 1) {
      EXPECT_EQ(a.capacity(), cap_misaligned) << "m " << m;
    }
  }
  Arena a0;
  a0.reset(s.aligned(), 4096);
  EXPECT_EQ(a0.capacity(), cap_misaligned + 64) << "an aligned base loses nothing to alignment";
}

TEST(Arena, PersistentAllocationsComeFromTheTailAligned) {
  Storage s(8192);
  uint8_t* base = s.aligned() + 5;  // misaligned on purpose
  const size_t bytes = 6400 + 64;
  Arena a;
  a.reset(base, bytes);
  const size_t cap = a.capacity();
  ASSERT_GE(cap, 6400u - 4 * 64);
  uint8_t* top = a.planned_base() + cap;
  ASSERT_TRUE(a.reserve_planned(640));
  EXPECT_EQ(a.planned_bytes(), 640u);
  uint8_t* const planned_end = a.planned_base() + 640;

  uint8_t* p1 = static_cast<uint8_t*>(a.alloc_persistent(1));
  ASSERT_NE(p1, nullptr);
  EXPECT_EQ(p1 + 64, top) << "the first persistent block is the top of the arena";
  uint8_t* p2 = static_cast<uint8_t*>(a.alloc_persistent(100));
  ASSERT_NE(p2, nullptr);
  EXPECT_EQ(p2 + 128, p1) << "the next one right below it, rounded to 64";
  uint8_t* p3 = static_cast<uint8_t*>(a.alloc_persistent(64));
  ASSERT_NE(p3, nullptr);
  EXPECT_EQ(p3 + 64, p2);
  for (const uint8_t* p : {p1, p2, p3}) EXPECT_EQ(addr(p) % 64, 0u);
  EXPECT_EQ(a.persistent_bytes(), 256u);
  EXPECT_LE(p1 + 64, base + bytes);

  // Keep allocating: every block stays clear of the planned region, and the tail stops
  // when it would cross it.
  size_t got = 256;
  uint8_t* lowest = p3;
  for (int i = 0; i < 1000; ++i) {
    uint8_t* p = static_cast<uint8_t*>(a.alloc_persistent(64));
    if (p == nullptr) break;
    EXPECT_EQ(p + 64, lowest);
    EXPECT_GE(p, planned_end) << "persistent block inside the planned region";
    lowest = p;
    got += 64;
  }
  EXPECT_EQ(a.alloc_persistent(1), nullptr) << "would cross into the planned region";
  EXPECT_EQ(a.persistent_bytes(), got) << "a failed allocation must not move the tail";
  EXPECT_LE(got + 640, cap);
  EXPECT_GE(got + 640 + 2 * 64, cap) << "the tail stopped long before the planned region";
  EXPECT_TRUE(a.contains(a.planned_base(), cap));
  EXPECT_FALSE(a.contains(a.planned_base(), cap + 1));
  EXPECT_FALSE(a.contains(a.planned_base() - 1, 1)) << "byte before the arena";
}

TEST(Arena, ReservePlannedFailsWhenTooBig) {
  Storage s(8192);
  Arena a;
  a.reset(s.aligned(), 4096);
  EXPECT_FALSE(a.reserve_planned(a.capacity() + 1));
  EXPECT_FALSE(a.reserve_planned(8192));
  const size_t most = max_planned(&a);
  ASSERT_NE(most, SIZE_MAX);
  EXPECT_LE(most, a.capacity());
  EXPECT_GE(most + 64, a.capacity()) << "the planned region can not use the arena";
  EXPECT_FALSE(a.reserve_planned(most + 1)) << "rounds up to most + 64";
  EXPECT_TRUE(a.reserve_planned(most - 63)) << "rounds up to most";
  EXPECT_EQ(a.planned_bytes(), most);
  EXPECT_EQ(a.alloc_persistent(64), nullptr) << "no room left for the tail";

  // Persistent first, then the planned region must fit in what is left: exactly the
  // persistent bytes less.
  a.reset(s.aligned(), 4096);
  ASSERT_NE(a.alloc_persistent(1000), nullptr);  // 1024
  EXPECT_EQ(a.persistent_bytes(), 1024u);
  EXPECT_EQ(max_planned(&a), most - 1024);
  EXPECT_FALSE(a.reserve_planned(most - 1024 + 1));
  EXPECT_EQ(a.planned_bytes(), most - 1024) << "a failed reservation keeps the previous one";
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

TEST(Arena, HugeRequestsFailInsteadOfWrapping) {
  // align_up(SIZE_MAX) wraps to 0 in size_t: a request near SIZE_MAX must still fail,
  // not succeed as a zero-byte allocation.
  Storage s(4096);
  Arena a;
  a.reset(s.aligned(), 4096);
  EXPECT_EQ(a.alloc_persistent(SIZE_MAX), nullptr);
  EXPECT_EQ(a.alloc_persistent(SIZE_MAX - 62), nullptr);
  EXPECT_EQ(a.persistent_bytes(), 0u);
  EXPECT_FALSE(a.reserve_planned(SIZE_MAX));
  EXPECT_FALSE(a.reserve_planned(SIZE_MAX - 62));
  EXPECT_EQ(a.planned_bytes(), 0u);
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

TEST(Arena, BytesNeededOverheadIsSmallAndConstant) {
  // bytes_needed = the 64-rounded sizes plus a fixed overhead (alignment slack, any guard
  // bytes), the same for every size.
  const size_t overhead = Arena::bytes_needed(64, 64) - 128;
  EXPECT_GE(overhead, 63u) << "less than one alignment of slack cannot cover every base";
  EXPECT_LE(overhead, 1024u);
  EXPECT_EQ(Arena::bytes_needed(4096, 640), 4096 + 640 + overhead);
  EXPECT_EQ(Arena::bytes_needed(1, 1), 64 + 64 + overhead);
  EXPECT_EQ(Arena::bytes_needed(size_t{1} << 30, 65), (size_t{1} << 30) + 128 + overhead);
}

// The three guards (before the planned region, between it and the persistent data, after
// the persistent data) catch a write into any one of their bytes; a null arena has nothing
// to guard. And contains() accepts exactly the ranges inside [begin, end].
TEST(Arena, GuardsCatchAWriteIntoAnyOfThemAndContainsIsExact) {
  const size_t planned = 256, persistent = 128;
  Storage s(Arena::bytes_needed(planned, persistent));
  Arena a;
  a.reset(s.aligned(), Arena::bytes_needed(planned, persistent));
  ASSERT_TRUE(a.reserve_planned(planned));
  uint8_t* p = static_cast<uint8_t*>(a.alloc_persistent(persistent));
  ASSERT_NE(p, nullptr);
  a.arm_canaries();
  EXPECT_TRUE(a.canaries_intact());
  uint8_t* const begin = a.planned_base();
  uint8_t* const end = p + persistent;
  // The byte just outside each region: below the planned base, just past the planned
  // region, just past the persistent data (the last byte of each 64-byte guard too).
  for (uint8_t* g : {begin - 1, begin - 64, begin + planned, begin + planned + 63, end, end + 63}) {
    const uint8_t keep = *g;
    *g = static_cast<uint8_t>(keep ^ 0x01);
    EXPECT_FALSE(a.canaries_intact()) << "guard byte at offset " << (g - begin);
    *g = keep;
    EXPECT_TRUE(a.canaries_intact());
  }
  // Writing inside the regions is not a guard violation.
  begin[0] = begin[planned - 1] = p[0] = p[persistent - 1] = 0x5a;
  EXPECT_TRUE(a.canaries_intact());

  EXPECT_TRUE(a.contains(begin, 0));
  EXPECT_TRUE(a.contains(begin, static_cast<size_t>(end - begin)));
  EXPECT_TRUE(a.contains(end, 0));
  EXPECT_FALSE(a.contains(begin, static_cast<size_t>(end - begin) + 1));
  EXPECT_FALSE(a.contains(begin - 1, 1));
  EXPECT_FALSE(a.contains(end + 1, 0));
  // The tail cannot grow into the planned region and its guard.
  EXPECT_EQ(a.alloc_persistent(64), nullptr);

  Arena none;
  none.reset(nullptr, 0);
  none.arm_canaries();  // nothing to write
  EXPECT_TRUE(none.canaries_intact());
  EXPECT_FALSE(none.contains(begin, 0));
}

}  // namespace
}  // namespace dtrt
