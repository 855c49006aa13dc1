// workers.h — a pool of worker threads that never ends the process.
#pragma once

#include <exception>
#include <mutex>
#include <string>
#include <system_error>
#include <thread>
#include <vector>

#include "ecoat/text.h"

namespace ecoat {

/// Runs `worker` on up to `threads` threads, this one among them, and waits
/// for all. The workers share their work (a counter they take items from),
/// so a thread that cannot be started (EAGAIN under a memory limit) leaves
/// its share to those that could; an exception a worker throws (std::bad_alloc)
/// is caught, the first one's text returned (empty when none): thrown out of
/// a thread it would have ended the process.
template <class F>
std::string run_workers(int threads, F&& worker)
{
    std::mutex mutex;
    std::string error;
    auto guarded = [&] {
        try {
            worker();
        } catch (const std::exception& e) {
            std::lock_guard<std::mutex> lock(mutex);
            if (error.empty()) error = error_text(e);
        }
    };
    {
        std::vector<std::jthread> pool;
        for (int t = 1; t < threads; ++t) {
            try {
                pool.emplace_back(guarded);
            } catch (const std::system_error&) {
                break;
            }
        }
        guarded();
    }  // joined here
    return error;
}

}  // namespace ecoat
