// SPDX-License-Identifier: Apache-2.0
#pragma once
// A mutex with priority inheritance (PTHREAD_PRIO_INHERIT): a real-time thread that waits for it
// lends its priority to the holder, so a normal thread preempted inside the critical section
// cannot hold the real-time one up. For std::lock_guard.

#include <pthread.h>

namespace joule::canopen {

class PiMutex {
 public:
  PiMutex() noexcept {
    pthread_mutexattr_t a;
    pthread_mutexattr_init(&a);
    pthread_mutexattr_setprotocol(&a, PTHREAD_PRIO_INHERIT);
    pthread_mutex_init(&m_, &a);
    pthread_mutexattr_destroy(&a);
  }
  ~PiMutex() { pthread_mutex_destroy(&m_); }
  PiMutex(const PiMutex&) = delete;
  PiMutex& operator=(const PiMutex&) = delete;
  void lock() noexcept { pthread_mutex_lock(&m_); }
  void unlock() noexcept { pthread_mutex_unlock(&m_); }

 private:
  pthread_mutex_t m_;
};

}  // namespace joule::canopen
