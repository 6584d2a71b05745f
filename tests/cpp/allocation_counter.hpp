#pragma once
// Counts every heap allocation of the test process, for the real-time steps that must allocate
// nothing (the embedded controller, the actuator's operators). Include it in exactly one source
// of a test executable: it replaces the global operator new and delete.
#include <atomic>
#include <cstdlib>
#include <new>

inline std::atomic<long> g_allocations{0};

void* operator new(std::size_t size) {
  ++g_allocations;
  if (void* memory = std::malloc(size ? size : 1)) return memory;
  throw std::bad_alloc();
}
void operator delete(void* memory) noexcept { std::free(memory); }
void operator delete(void* memory, std::size_t) noexcept { std::free(memory); }
