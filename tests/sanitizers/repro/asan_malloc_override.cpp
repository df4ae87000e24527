// Minimal reproduction of why ttvla_tests_unit_policy stopped before main under ASan (clang 14,
// glibc 2.36): a program that replaces malloc with glibc's __libc_malloc, as test_model.cpp's
// allocation counter did, pairs glibc's malloc with ASan's free. ASan's start-up looks up its
// interceptors with dlsym; a failed lookup leaves a dlerror string that glibc allocated, the next
// one frees it through ASan's free, which reports a free of memory it never allocated before its
// thread registry exists:
//
//   clang++ -fsanitize=address asan_malloc_override.cpp -o repro && ./repro
//     -> AddressSanitizer: CHECK failed: asan_posix.cpp:124 "((tsd_key_inited)) != (0)"
#include <cstddef>

extern "C" void* __libc_malloc(size_t size);
extern "C" void* malloc(size_t size) noexcept { return __libc_malloc(size); }

int main() { return 0; }
