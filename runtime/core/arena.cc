#include "runtime/core/arena.h"

namespace dtrt {

void Arena::reset(uint8_t* base, size_t bytes) {
  const uintptr_t b = reinterpret_cast<uintptr_t>(base);
  const uintptr_t aligned = (b + kArenaAlign - 1) & ~static_cast<uintptr_t>(kArenaAlign - 1);
  const uintptr_t end = (b + bytes) & ~static_cast<uintptr_t>(kArenaAlign - 1);
  if (base == nullptr || end <= aligned) {
    begin_ = end_ = tail_ = nullptr;
  } else {
    begin_ = reinterpret_cast<uint8_t*>(aligned);
    end_ = reinterpret_cast<uint8_t*>(end);
    tail_ = end_;
  }
  planned_ = 0;
}

void* Arena::alloc_persistent(size_t bytes) {
  const size_t need = align_up(bytes);
  if (begin_ == nullptr || need > static_cast<size_t>(tail_ - begin_) - planned_) return nullptr;
  tail_ -= need;
  return tail_;
}

bool Arena::reserve_planned(size_t bytes) {
  const size_t need = align_up(bytes);
  if (begin_ == nullptr) return bytes == 0;
  if (need > static_cast<size_t>(tail_ - begin_)) return false;
  planned_ = need;
  return true;
}

bool Arena::contains(const void* p, size_t bytes) const {
  const uint8_t* q = static_cast<const uint8_t*>(p);
  return begin_ != nullptr && q >= begin_ && q <= end_ && bytes <= static_cast<size_t>(end_ - q);
}

}  // namespace dtrt
