#pragma once
// The one small cache for "the last few" (rocket files parsed, two-body models, misalignment
// rate maps): N entries, the oldest overwritten, thread-safe. Lookups compare whole keys, so
// an entry is reused only for exactly what made it; values are copied out, and what is
// computed for a miss is computed outside the lock (two threads may both compute one value,
// never a wrong one).

#include <array>
#include <cstddef>
#include <mutex>
#include <optional>
#include <utility>

namespace lever {

template <class Key, class Value, std::size_t N>
class RecentCache {
 public:
  /// The value of the first entry whose key satisfies `matches`, if any.
  template <class Match>
  std::optional<Value> find_if(Match&& matches) const {
    const std::lock_guard<std::mutex> lock(mutex_);
    for (const Entry& e : entries_) {
      if (e.valid && matches(e.key)) return e.value;
    }
    return std::nullopt;
  }
  std::optional<Value> find(const Key& key) const {
    return find_if([&](const Key& k) { return k == key; });
  }
  /// Keep (key, value) in place of the oldest entry.
  void remember(Key key, Value value) {
    const std::lock_guard<std::mutex> lock(mutex_);
    entries_[next_] = Entry{true, std::move(key), std::move(value)};
    next_ = (next_ + 1) % N;
  }

 private:
  struct Entry {
    bool valid = false;
    Key key{};
    Value value{};
  };
  mutable std::mutex mutex_;
  std::array<Entry, N> entries_{};
  std::size_t next_ = 0;
};

}  // namespace lever
