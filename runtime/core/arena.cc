#include "runtime/core/arena.h"

namespace dtrt {

void Arena::reset(uint8_t* base, size_t bytes) {
  const uintptr_t b = reinterpret_cast<uintptr_t>(base);
  const uintptr_t aligned = (b + kArenaAlign - 1) & ~static_cast<uintptr_t>(kArenaAlign - 1);
  const uintptr_t end = (b + bytes) & ~static_cast<uintptr_t>(kArenaAlign - 1);
  if (base == nullptr || end < aligned + 2 * kCanaryBytes) {
    begin_ = end_ = tail_ = nullptr;
  } else {
    begin_ = reinterpret_cast<uint8_t*>(aligned) + kCanaryBytes;
    end_ = reinterpret_cast<uint8_t*>(end) - kCanaryBytes;
    tail_ = end_;
  }
  planned_ = 0;
}

void* Arena::alloc_persistent(size_t bytes) {
  if (begin_ == nullptr || bytes > capacity()) return nullptr;  // also keeps align_up from wrapping
  const size_t need = align_up(bytes);
  // Canary 1 sits between the planned region and the persistent data, reserved or not yet.
  const size_t reserved = planned_ + kCanaryBytes;
  const size_t space = static_cast<size_t>(tail_ - begin_);
  if (reserved > space || need > space - reserved) return nullptr;
  tail_ -= need;
  return tail_;
}

bool Arena::reserve_planned(size_t bytes) {
  if (begin_ == nullptr) return bytes == 0;
  if (bytes > capacity()) return false;  // also keeps align_up from wrapping
  const size_t need = align_up(bytes);
  if (need + kCanaryBytes > static_cast<size_t>(tail_ - begin_)) return false;
  planned_ = need;
  return true;
}

namespace {
constexpr uint8_t kCanaryByte = 0xA5;
}  // namespace

uint8_t* Arena::canary(int i) const {
  if (i == 0) return begin_ - kCanaryBytes;
  if (i == 1) return begin_ + planned_;
  return end_;
}

void Arena::arm_canaries() {
  if (begin_ == nullptr) return;
  for (int i = 0; i < 3; ++i)
    for (size_t k = 0; k < kCanaryBytes; ++k) canary(i)[k] = static_cast<uint8_t>(kCanaryByte ^ k);
}

bool Arena::canaries_intact() const {
  if (begin_ == nullptr) return true;
  for (int i = 0; i < 3; ++i)
    for (size_t k = 0; k < kCanaryBytes; ++k)
      if (canary(i)[k] != static_cast<uint8_t>(kCanaryByte ^ k)) return false;
  return true;
}

bool Arena::contains(const void* p, size_t bytes) const {
  const uint8_t* q = static_cast<const uint8_t*>(p);
  return begin_ != nullptr && q >= begin_ && q <= end_ && bytes <= static_cast<size_t>(end_ - q);
}

}  // namespace dtrt
