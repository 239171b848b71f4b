// Shared by the two halves of the drivetok extension module (_native.cc: the Tokenizer and
// token files; _native_dataset.cc: datasets and the shard writer): a failed Status becomes
// drivetok.Error (a RuntimeError) carrying the runtime's message, which names the file.
#pragma once
#include <pybind11/pybind11.h>

#include <stdexcept>
#include <string>

#include "runtime/core/status.h"

namespace dtpy {

struct Error : std::runtime_error {
  using std::runtime_error::runtime_error;
};

inline void check(const dtrt::Status& s) {
  if (!s.ok()) throw Error(s.message);
}

void bind_dataset(pybind11::module_& m);

}  // namespace dtpy
