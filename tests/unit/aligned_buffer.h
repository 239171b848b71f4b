// A 64-byte-aligned scratch buffer for the kernel tests (pack and attention scratch): the
// fast kernels may use aligned loads on the scratch the runtime's arena hands them, so the
// tests hand them the same alignment.
#pragma once
#include <cstddef>
#include <cstdint>
#include <vector>

namespace dtrt {

struct AlignedBuffer {
  std::vector<uint8_t> store;
  void* p;
  explicit AlignedBuffer(size_t n) : store(n + 64) {
    p = store.data() + (64 - reinterpret_cast<uintptr_t>(store.data()) % 64) % 64;
  }
};

}  // namespace dtrt
