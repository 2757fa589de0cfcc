#ifndef pfem_worker_pool_h
#define pfem_worker_pool_h

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <exception>
#include <functional>
#include <mutex>
#include <thread>
#include <vector>

namespace PFEM
{
  /**
   * A fixed team of threads for the supernodal factorisation and its
   * solves, which run once or more per Picard iteration, and for the P1-P1
   * assembly when the cells follow the space (FlowProblem::
   * cells_follow_space). Starting a thread or waking a
   * sleeping one costs 40-70 us on the 2-core VMs, about 6% of a small
   * column's linear solve (1.1 ms): so a helper that has finished a job
   * keeps polling for the next one for `spin_time`, yielding its core to
   * any other runnable thread (the test suite, two runs at a time, is not
   * slowed by it), and only then sleeps until woken.
   *
   * One job at a time, from one calling thread; a job must not start
   * another.
   */
  class WorkerPool
  {
  public:
    /// A pool of `n_threads` threads: the caller and n_threads - 1 helpers.
    WorkerPool(const unsigned int n_threads, const std::chrono::microseconds spin_time);

    ~WorkerPool();

    WorkerPool(const WorkerPool &) = delete;
    WorkerPool &
    operator=(const WorkerPool &) = delete;

    /// Threads of the pool, the caller included.
    unsigned int
    size() const
    {
      return helpers.size() + 1;
    }

    /// Run work(t) for t = 0, ..., n - 1 and return when all are done:
    /// t = 0 and every t >= size() on the calling thread, the others on
    /// the helpers. Rethrows the failure of the lowest t.
    void
    run(const unsigned int n, const std::function<void(unsigned int)> &work);

  private:
    /// Helper t's loop: poll, sleep, run its job of each generation.
    void
    serve(const unsigned int t);

    /// Job t of the current generation; its failure goes to failure[t].
    void
    run_job(const unsigned int t);

    const std::chrono::microseconds spin_time;
    std::vector<std::thread>        helpers;

    std::mutex              mutex; ///< guards `generation` changes and sleeping
    std::condition_variable wake;
    bool                    stopping = false;

    /// A new job is published by incrementing `generation`.
    std::atomic<std::uint64_t>               generation{0};
    std::atomic<unsigned int>                unfinished{0};
    const std::function<void(unsigned int)> *job    = nullptr;
    unsigned int                             n_jobs = 0;
    std::vector<std::exception_ptr>          failure;
  };

  /// The program's pool: worker_threads() threads.
  WorkerPool &
  worker_pool();

  /// DEAL_II_NUM_THREADS where that is a positive number (at most the
  /// number of cores), else all cores. Only the pool's jobs use them, each
  /// summing in the one-thread order: the rest of the program runs on one
  /// thread (MPI_InitFinalize in main()), because with deal.II's own
  /// threads on, the column tests' results changed in their 10th digit.
  unsigned int
  worker_threads();
} // namespace PFEM

#endif
