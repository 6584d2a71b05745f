// The fuzz targets' view of libFuzzer's input: typed values taken from the front of the bytes
// (raw, so every bit pattern of a double, NaN and infinities included, reaches the C API).
#pragma once

#include <cstddef>
#include <cstdint>
#include <cstring>

namespace phrod::fuzz {

struct Reader {
  const std::uint8_t* data;
  std::size_t size;

  // Copies the next sizeof(T) bytes into value; false (value untouched) when too few are left.
  template <typename T>
  bool take(T& value) {
    if (size < sizeof(T)) return false;
    std::memcpy(&value, data, sizeof(T));
    data += sizeof(T);
    size -= sizeof(T);
    return true;
  }
};

}  // namespace phrod::fuzz
