// How long libtorch's OpenMP threads (libgomp) spin at a barrier before they sleep. libgomp reads
// it from the environment once, in its constructor, and libc resets the environment to the
// kernel's after any earlier setenv(); so this entry of the executable's .preinit_array, which
// runs before every shared library's constructor, re-executes the program once with the setting
// added (about 20 ms of dynamic loading; nothing has been initialised yet).
//
// libgomp's default spin (GOMP_SPINCOUNT 300000 pause loops, milliseconds on this CPU) holds a
// core for a whole time slice: with two busy processes on 2 cores each spins while the other's
// thread needs the core, and a `fast` job took 175 s instead of 13. Its spin also depends on how
// many teams the process has: a service worker's team beside the model-loading one was throttled
// to sleep at every parallel region, 15-25 % slower than `stylize`. A short spin, the same
// however many teams exist (the active policy's throttled count is capped by it), keeps the speed
// of spinning alone (deploy/bench_openmp_spin.sh). A user's own setting of either variable wins.

#include <unistd.h>

#include <cstdlib>
#include <cstring>

namespace {

bool has_variable(char** env, const char* prefix) {
  for (char** entry = env; *entry; ++entry) {
    if (std::strncmp(*entry, prefix, std::strlen(prefix)) == 0) return true;
  }
  return false;
}

void short_openmp_spin(int, char** argv, char** env) {
  if (has_variable(env, "OMP_WAIT_POLICY=") || has_variable(env, "GOMP_SPINCOUNT=")) return;
  size_t count = 0;
  while (env[count]) ++count;
  auto** with_spin = static_cast<char**>(std::malloc((count + 3) * sizeof(char*)));
  if (!with_spin) return;
  std::memcpy(with_spin, env, count * sizeof(char*));
  with_spin[count] = const_cast<char*>("OMP_WAIT_POLICY=active");
  with_spin[count + 1] = const_cast<char*>("GOMP_SPINCOUNT=1000");
  with_spin[count + 2] = nullptr;
  execve("/proc/self/exe", argv, with_spin);
  std::free(with_spin);  // no /proc: carry on with libgomp's defaults
}

using PreinitFunction = void (*)(int, char**, char**);
__attribute__((section(".preinit_array"), used)) const PreinitFunction kShortOpenmpSpin =
    short_openmp_spin;

}  // namespace
