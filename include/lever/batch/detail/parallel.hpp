#pragma once
// Internal to the batch layer: its one parallel loop, on std::thread. No task library is
// needed: a flight's result never depends on which thread fitted it or when (the final files
// are written in path order, docs/batch.md), and leaving TBB out spares every `lever-fit`
// command loading it.

#include <cstddef>
#include <functional>

namespace lever::detail {

/// Worker threads for --jobs: `jobs` when > 0, else the CPUs this process may run on
/// (sched_getaffinity: a Slurm task's allocation, not the whole node).
int concurrency(int jobs);

/// Call fn(i) for every i in [0, n) on `threads` threads (the calling thread is one of them),
/// each taking the next index from a shared counter, so indices start in increasing order.
/// No new index is taken once `stop` (when given) returns true, or after fn threw: the first
/// exception is rethrown here once every thread has finished its current call.
void parallel_indices(std::size_t n, int threads, const std::function<void(std::size_t)>& fn,
                      const std::function<bool()>& stop = {});

}  // namespace lever::detail
