// source_worker.h — the small thread pool behind the asynchronous instruction sources
// (text_source.h, store_source.h, openai_source.h): runs functions at or after a time point on
// its own threads, in time order (ties in submission order), and drops what has not started when
// it is destroyed — which is how a destroyed source drops its undelivered answers
// (serve/instructor.h).
//
// Ownership: the worker owns the queued functions; destroying it destroys the pending ones
// uncalled, waits for the running ones and joins its threads.
// Thread-safety: Schedule may be called from any thread concurrently (also from a scheduled
// function); the destructor must not run on one of the worker's own threads.
#pragma once

#include <chrono>
#include <condition_variable>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <mutex>
#include <queue>
#include <thread>
#include <vector>

namespace demian::serve {

class SourceWorker {
 public:
  // `threads` threads; at most `max_queue` functions waiting to start.
  SourceWorker(int threads, size_t max_queue);
  ~SourceWorker();
  SourceWorker(const SourceWorker&) = delete;
  SourceWorker& operator=(const SourceWorker&) = delete;

  // Runs `fn` at or after `when`. Returns false (and drops `fn`) when the queue is full.
  bool Schedule(std::chrono::steady_clock::time_point when, std::function<void()> fn);

 private:
  struct Item {
    std::chrono::steady_clock::time_point when;
    uint64_t seq;
    std::function<void()> fn;
    bool operator>(const Item& o) const { return when != o.when ? when > o.when : seq > o.seq; }
  };

  void Loop();

  std::mutex mu_;
  std::condition_variable cv_;
  std::priority_queue<Item, std::vector<Item>, std::greater<Item>> queue_;
  uint64_t seq_ = 0;
  bool stop_ = false;
  size_t max_queue_;
  std::vector<std::thread> threads_;
};

}  // namespace demian::serve
