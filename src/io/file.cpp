#include "lever/io/file.hpp"

#include <fcntl.h>
#include <sys/stat.h>
#include <sys/uio.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <stdexcept>

#include <fmt/format.h>

#include "lever/errors.hpp"

namespace lever {

void Fd::reset() {
  if (fd_ >= 0) ::close(fd_);
  fd_ = -1;
}

int read_whole_file(const std::filesystem::path& path, std::string& text,
                    const std::function<void(std::uintmax_t)>& check_size) {
  const Fd fd(::open(path.c_str(), O_RDONLY | O_CLOEXEC));
  if (!fd) return errno;
  struct stat st {};
  if (::fstat(fd.get(), &st) != 0) return errno;
  if (S_ISDIR(st.st_mode)) return EISDIR;
  const bool sized = S_ISREG(st.st_mode) && st.st_size > 0;
  const auto size = sized ? static_cast<std::uintmax_t>(st.st_size) : 0;
  if (sized && check_size) check_size(size);
  text.assign(sized ? static_cast<std::size_t>(size) : 4096, '\0');
  std::size_t got = 0;
  for (;;) {
    if (got == text.size()) {
      if (sized) break;  // all of it, as fstat saw it
      text.resize(2 * text.size());
    }
    const ssize_t n = ::read(fd.get(), text.data() + got, text.size() - got);
    if (n < 0) {
      if (errno == EINTR) continue;
      return kReadFailed;
    }
    if (n == 0) break;
    got += static_cast<std::size_t>(n);
  }
  text.resize(got);
  return 0;
}

std::optional<std::string> try_read_whole_file(const std::filesystem::path& path) {
  std::string text;
  if (read_whole_file(path, text) != 0) return std::nullopt;
  return text;
}

std::string read_input_file(const std::filesystem::path& path, const std::string& name,
                            const std::function<void(std::uintmax_t)>& check_size) {
  std::string text;
  const int error = read_whole_file(path, text, check_size);
  if (error == 0) return text;
  if (error == EISDIR) throw InputError(name, 0, 0, "cannot read file: is a directory");
  if (error == kReadFailed) throw InputError(name, 0, 0, "cannot read file: read error");
  throw InputError(name, 0, 0, fmt::format("cannot read file: {}", std::strerror(error)));
}

void write_all(int fd, std::string_view data, const std::filesystem::path& what) {
  while (!data.empty()) {
    const ssize_t n = ::write(fd, data.data(), data.size());
    if (n < 0) {
      if (errno == EINTR) continue;
      throw std::runtime_error(fmt::format("{}: write error: {}", what.string(), std::strerror(errno)));
    }
    data.remove_prefix(static_cast<std::size_t>(n));
  }
}

void write_all(int fd, std::vector<std::string_view>& parts, const std::filesystem::path& what) {
  static const std::size_t iov_max = [] {
    const long m = ::sysconf(_SC_IOV_MAX);
    return m > 0 ? static_cast<std::size_t>(m) : std::size_t{16};
  }();
  std::vector<iovec> iov;
  iov.reserve(std::min(parts.size(), iov_max));
  std::size_t first = 0;  // parts before it are written
  while (first < parts.size()) {
    if (parts[first].empty()) {
      ++first;
      continue;
    }
    iov.clear();
    for (std::size_t k = first; k < parts.size() && iov.size() < iov_max; ++k) {
      if (!parts[k].empty()) iov.push_back({const_cast<char*>(parts[k].data()), parts[k].size()});
    }
    const ssize_t n = ::writev(fd, iov.data(), static_cast<int>(iov.size()));
    if (n < 0) {
      if (errno == EINTR) continue;
      throw std::runtime_error(fmt::format("{}: write error: {}", what.string(), std::strerror(errno)));
    }
    // Step past what was written: whole pieces, then the front of a piece cut short.
    auto left = static_cast<std::size_t>(n);
    while (first < parts.size() && left >= parts[first].size()) left -= parts[first++].size();
    if (left > 0) parts[first].remove_prefix(left);
  }
  parts.clear();
}

void fsync_folder(const std::filesystem::path& dir) {
  const Fd fd(::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC));
  if (fd) (void)::fsync(fd.get());
}

}  // namespace lever
