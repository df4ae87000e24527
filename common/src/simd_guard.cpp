// Stops a binary built for a SIMD level its CPU lacks (say x86-64-v4, AVX-512, on an AVX2-only
// machine) before any of its code runs, with the fix, instead of an illegal-instruction crash
// somewhere in Eigen. Linked into every executable that uses ttvla_common (common/CMakeLists.txt);
// the build's TTVLA_SIMD=auto also runs it, built at each level, to pick the level the host runs.
#include <cstdio>
#include <cstdlib>

#ifndef TTVLA_SIMD_LEVEL
#define TTVLA_SIMD_LEVEL "this level"  // the build's probe compiles this file on its own
#endif

namespace {

// Compiled for baseline x86-64 whatever -march says, so the check itself runs on any CPU; it
// runs before the C++ static initialisers of default priority.
__attribute__((constructor(101), target("arch=x86-64"))) void require_build_simd_level() {
  __builtin_cpu_init();
  const char* missing = nullptr;
#if defined(__AVX512F__)
  if (!__builtin_cpu_supports("avx512f") || !__builtin_cpu_supports("avx512bw") ||
      !__builtin_cpu_supports("avx512cd") || !__builtin_cpu_supports("avx512dq") ||
      !__builtin_cpu_supports("avx512vl"))
    missing = "AVX-512 (F, BW, CD, DQ, VL)";
#endif
#if defined(__AVX2__)
  if (!missing && (!__builtin_cpu_supports("avx2") || !__builtin_cpu_supports("fma"))) missing = "AVX2 and FMA";
#endif
  if (missing) {
    std::fprintf(stderr,
                 "ttvla: this binary was built with -march=%s, but this CPU lacks %s; rebuild with "
                 "-DTTVLA_SIMD=auto on this machine, or -DTTVLA_SIMD=x86-64-v3 for any recent x86-64\n",
                 TTVLA_SIMD_LEVEL, missing);
    std::_Exit(70);  // EX_SOFTWARE
  }
}

}  // namespace
