#include <deal.II/base/multithread_info.h>

#include <pfem/worker_pool.h>

#include <cstdlib>
#include <system_error>

namespace PFEM
{
  WorkerPool::WorkerPool(const unsigned int n_threads, const std::chrono::microseconds spin_time)
    : spin_time(spin_time)
  {
    // A helper that cannot be started leaves a smaller pool.
    try
      {
        for (unsigned int t = 1; t < n_threads; ++t)
          helpers.emplace_back(&WorkerPool::serve, this, t);
      }
    catch (const std::system_error &)
      {}
  }



  WorkerPool::~WorkerPool()
  {
    {
      std::lock_guard<std::mutex> lock(mutex);
      stopping = true;
      ++generation;
    }
    wake.notify_all();
    for (std::thread &helper : helpers)
      helper.join();
  }



  void
  WorkerPool::run(const unsigned int n, const std::function<void(unsigned int)> &work)
  {
    failure.assign(n, nullptr);
    job    = &work;
    n_jobs = n;
    if (n > 1)
      {
        unfinished = helpers.size();
        {
          std::lock_guard<std::mutex> lock(mutex);
          ++generation;
        }
        wake.notify_all();
      }
    run_job(0);
    // Jobs beyond the helpers (a smaller pool than asked for) run here.
    for (unsigned int t = size(); t < n; ++t)
      run_job(t);
    if (n > 1)
      while (unfinished.load(std::memory_order_acquire) != 0)
        std::this_thread::yield();
    for (const std::exception_ptr &error : failure)
      if (error)
        std::rethrow_exception(error);
  }



  void
  WorkerPool::serve(const unsigned int t)
  {
    std::uint64_t seen = 0;
    for (;;)
      {
        const auto start = std::chrono::steady_clock::now();
        while (generation.load(std::memory_order_acquire) == seen &&
               std::chrono::steady_clock::now() - start < spin_time)
          std::this_thread::yield();
        {
          std::unique_lock<std::mutex> lock(mutex);
          wake.wait(lock, [this, seen] { return generation.load() != seen; });
          seen = generation.load();
          if (stopping)
            return;
        }
        if (t < n_jobs)
          run_job(t);
        unfinished.fetch_sub(1, std::memory_order_release);
      }
  }



  void
  WorkerPool::run_job(const unsigned int t)
  {
    try
      {
        (*job)(t);
      }
    catch (...)
      {
        failure[t] = std::current_exception();
      }
  }



  unsigned int
  worker_threads()
  {
    static const unsigned int threads = []() -> unsigned int {
      if (const char *text = std::getenv("DEAL_II_NUM_THREADS"))
        {
          char      *end   = nullptr;
          const long count = std::strtol(text, &end, 10);
          if (end != text && *end == '\0' && count > 0)
            return std::min<long>(count, dealii::MultithreadInfo::n_cores());
        }
      return dealii::MultithreadInfo::n_cores();
    }();
    return threads;
  }



  WorkerPool &
  worker_pool()
  {
    // Polling through the assembly between two factorisations (0.4 ms an
    // iteration on a small column at 1.5 mm).
    static WorkerPool pool(worker_threads(), std::chrono::microseconds(2000));
    return pool;
  }
} // namespace PFEM
