#pragma once
// Runs one of the built executables the way a user's shell would, capturing exit status,
// standard output and standard error (for the command-line tests).
#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

namespace lever::test {

struct CommandResult {
  int exit_code = -1;
  std::string out;
  std::string err;
};

inline std::string slurp(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

/// A fresh scratch folder under the build tree, emptied first. It is private to this process:
/// ctest runs each test case as its own process, in parallel, and two processes sharing a
/// folder would overwrite each other's archives midway.
inline std::filesystem::path scratch_dir(const std::string& name) {
  const std::filesystem::path dir =
      std::filesystem::path(LEVER_BINARY_DIR) / "test-scratch" / std::to_string(::getpid()) / name;
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir;
}

/// `tool` is an executable name in the build folder; `args` is appended verbatim (shell syntax).
inline CommandResult run_tool(const std::string& tool, const std::string& args) {
  static int counter = 0;
  const std::filesystem::path dir = std::filesystem::path(LEVER_BINARY_DIR) / "test-scratch" / "cmd";
  std::filesystem::create_directories(dir);
  const std::string stem = std::to_string(::getpid()) + "-" + std::to_string(counter++);
  const std::filesystem::path out = dir / (stem + ".out"), err = dir / (stem + ".err");
  const std::string command = std::string(LEVER_BINARY_DIR) + "/" + tool + " " + args + " >" + out.string() +
                              " 2>" + err.string() + " </dev/null";
  const int status = std::system(command.c_str());
  CommandResult r;
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  r.out = slurp(out);
  r.err = slurp(err);
  std::filesystem::remove(out);
  std::filesystem::remove(err);
  return r;
}

}  // namespace lever::test
