#include "lever/io/atomic_file.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstring>
#include <stdexcept>
#include <string>
#include <utility>

#include <fmt/format.h>

#include "lever/io/file.hpp"

namespace lever {

namespace {

[[noreturn]] void fail(const std::filesystem::path& tmp, const std::filesystem::path& path, const char* what) {
  const std::string reason = std::strerror(errno);
  ::unlink(tmp.c_str());
  throw std::runtime_error(fmt::format("{}: cannot {}: {}", path.string(), what, reason));
}

}  // namespace

std::filesystem::path temporary_path_for(const std::filesystem::path& path) {
  static std::atomic<unsigned> counter{0};
  const std::filesystem::path dir = path.has_parent_path() ? path.parent_path() : ".";
  return dir / fmt::format(".{}.tmp.{}.{}", path.filename().string(), ::getpid(), counter++);
}

namespace {
constexpr std::size_t kAtomicBuffer = 1 << 20;  // appends gathered into writes of this size
}  // namespace

AtomicFile::AtomicFile(std::filesystem::path target) : target_(std::move(target)), tmp_(temporary_path_for(target_)) {
  fd_ = Fd(::open(tmp_.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644));
  if (!fd_) fail("create temporary file");
}

AtomicFile::~AtomicFile() {
  fd_.reset();
  if (!committed_) ::unlink(tmp_.c_str());
}

void AtomicFile::append(std::string_view s) {
  if (buffer_.empty() && s.size() >= kAtomicBuffer) {
    write_all(fd_.get(), s, target_);  // a large piece straight through, not copied
    return;
  }
  buffer_ += s;
  if (buffer_.size() >= kAtomicBuffer) drain();
}

void AtomicFile::drain() {
  write_all(fd_.get(), buffer_, target_);
  buffer_.clear();
}

void AtomicFile::fail(const char* what) {
  const std::string reason = std::strerror(errno);
  throw std::runtime_error(fmt::format("{}: cannot {}: {}", target_.string(), what, reason));
}

void AtomicFile::commit() {
  drain();
  if (::fsync(fd_.get()) != 0) fail("flush");
  if (::close(fd_.release()) != 0) fail("close");
  if (::rename(tmp_.c_str(), target_.c_str()) != 0) fail("rename temporary file");
  committed_ = true;
}

void write_file_atomically(const std::filesystem::path& path, std::string_view content) {
  AtomicFile file(path);
  file.append(content);
  file.commit();
}

void rename_into_place(const std::filesystem::path& from, const std::filesystem::path& path) {
  if (::rename(from.c_str(), path.c_str()) != 0) {
    throw std::runtime_error(fmt::format("{}: cannot rename into place: {}", path.string(), std::strerror(errno)));
  }
}

void commit_temporary_file(const std::filesystem::path& tmp, const std::filesystem::path& path) {
  {
    const Fd fd(::open(tmp.c_str(), O_RDONLY | O_CLOEXEC));
    if (!fd) fail(tmp, path, "open the temporary file");
    if (::fsync(fd.get()) != 0) fail(tmp, path, "flush");
  }
  if (::rename(tmp.c_str(), path.c_str()) != 0) fail(tmp, path, "rename temporary file");
}

}  // namespace lever
