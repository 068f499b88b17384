// runtime.h — how the processes that run LibTorch set up threading (plain C++; no LibTorch here).
//
// Debian's LibTorch parallelises with OpenMP and multiplies matrices with the system BLAS
// (OpenBLAS with libopenblas0-pthread), which has its own thread pool. Both pools busy-wait
// between operations by default; on a machine whose cores are shared (other processes, the
// other pool) a spinning worker holds a core the working one needs, and a step takes many times
// longer (measured here on 2 shared cores: one policy inference 1.3 s instead of 17 ms, training
// 2-11 samples/s instead of 27). So:
//   - LibTorch's intra-op pool gets `threads` threads and OpenBLAS one (ConfigureThreads; LibTorch
//     splits the work of an operation across its threads, a nested BLAS pool only competes);
//   - OpenMP waits passively (OMP_WAIT_POLICY=PASSIVE). libgomp reads that variable when it is
//     loaded, before main, so RelaunchWithPassiveOpenMp re-executes the program with it set when
//     the environment does not say otherwise (an explicit OMP_WAIT_POLICY is respected).
//
// And the allocator: LibTorch's CPU kernels allocate and free buffers of tens of megabytes every
// step (im2col for the convolutions, activations and their gradients). glibc serves each with a
// fresh mmap and unmaps it on free, so every step page-faults the same memory in again; on this
// VM that tripled a training step (2.2 -> 6.0 steps/s with the recipe's model at one thread,
// system time 3.1 -> 0.55 s in 30 steps). KeepFreedMemory serves every block from the heap and
// keeps freed memory for reuse (peak RSS unchanged: the blocks are reused, not added).
//
// Thread-safety: call these before starting threads (they change process-wide settings).
#pragma once

namespace demian::learn {

// The threads LibTorch uses for `threads` (0 = the machine's cores).
int ResolveThreads(int threads);

// Re-executes /proc/self/exe with `prefix` + argv[0..argc) and OMP_WAIT_POLICY=PASSIVE unless
// OMP_WAIT_POLICY is already set. Returns (doing nothing) when it is set or the exec fails.
// `prefix` is the argument before argv (the binary name for a subcommand's argv), or nullptr.
void RelaunchWithPassiveOpenMp(int argc, char** argv, const char* prefix = nullptr);

// mallopt: no mmap'ed blocks, no trimming of the heap's free top. A no-op when GLIBC_TUNABLES is
// set (an experiment's own allocator settings win).
void KeepFreedMemory();

}  // namespace demian::learn
