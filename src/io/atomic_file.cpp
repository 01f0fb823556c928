#include "lever/io/atomic_file.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstring>
#include <stdexcept>
#include <string>

#include <fmt/format.h>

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

void write_file_atomically(const std::filesystem::path& path, std::string_view content) {
  const std::filesystem::path tmp = temporary_path_for(path);
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) fail(tmp, path, "create temporary file");
  std::size_t written = 0;
  while (written < content.size()) {
    const ssize_t n = ::write(fd, content.data() + written, content.size() - written);
    if (n < 0) {
      if (errno == EINTR) continue;
      ::close(fd);
      fail(tmp, path, "write");
    }
    written += static_cast<std::size_t>(n);
  }
  if (::fsync(fd) != 0) {
    ::close(fd);
    fail(tmp, path, "flush");
  }
  if (::close(fd) != 0) fail(tmp, path, "close");
  if (::rename(tmp.c_str(), path.c_str()) != 0) fail(tmp, path, "rename temporary file");
}

void commit_temporary_file(const std::filesystem::path& tmp, const std::filesystem::path& path) {
  const int fd = ::open(tmp.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) fail(tmp, path, "open the temporary file");
  if (::fsync(fd) != 0) {
    ::close(fd);
    fail(tmp, path, "flush");
  }
  ::close(fd);
  if (::rename(tmp.c_str(), path.c_str()) != 0) fail(tmp, path, "rename temporary file");
}

}  // namespace lever
