// The layer rule of docs/architecture.md on the real tree (tools/check-includes.py), and proof
// that the check can fail: a tree with one include of a later layer is refused with its line.
#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include <catch2/catch.hpp>

namespace fs = std::filesystem;

namespace {

struct Checked {
  int status = -1;
  std::string out;
};

Checked check_includes(const fs::path& root, const fs::path& scratch) {
  const fs::path out = scratch / "check.out";
  const std::string cmd = "python3 '" + std::string(LEVER_SOURCE_DIR) + "/tools/check-includes.py' '" + root.string() +
                          "' >'" + out.string() + "' 2>&1";
  const int raw = std::system(cmd.c_str());
  Checked c;
  c.status = WIFEXITED(raw) ? WEXITSTATUS(raw) : -1;
  std::ifstream in(out);
  std::ostringstream text;
  text << in.rdbuf();
  c.out = text.str();
  return c;
}

void write(const fs::path& path, const std::string& text) {
  fs::create_directories(path.parent_path());
  std::ofstream(path) << text;
}

// A scratch folder removed at the end of the case.
struct Scratch {
  fs::path dir;
  Scratch() {
    dir = fs::temp_directory_path() / ("lever-include-rules-" + std::to_string(::getpid()));
    fs::remove_all(dir);
    fs::create_directories(dir);
  }
  ~Scratch() { fs::remove_all(dir); }
};

}  // namespace

TEST_CASE("every include of src/ and include/ keeps docs/architecture.md's layer order", "[architecture]") {
  Scratch s;
  const Checked c = check_includes(LEVER_SOURCE_DIR, s.dir);
  INFO(c.out);
  CHECK(c.out.empty());
  CHECK(c.status == 0);
}

TEST_CASE("the include check refuses a later layer, a private header of another folder, a cycle of modules and an unknown layer",
          "[architecture]") {
  Scratch s;
  const fs::path root = s.dir / "tree";
  fs::create_directories(root / "docs");
  fs::copy_file(fs::path(LEVER_SOURCE_DIR) / "docs" / "architecture.md", root / "docs" / "architecture.md");
  write(root / "include/lever/io/beam_file.hpp", "#pragma once\n#include \"lever/model/modal_model.hpp\"\n");
  write(root / "src/model/good.cpp", "#include \"lever/errors.hpp\"\n#include <vector>\n");
  SECTION("a clean tree passes") {
    const Checked c = check_includes(root, s.dir);
    INFO(c.out);
    CHECK(c.status == 0);
  }
  SECTION("model including io fails, naming the file and line") {
    write(root / "src/model/modal_model.cpp", "// beam\n#include \"lever/io/detail/toml_input.hpp\"\n");
    const Checked c = check_includes(root, s.dir);
    CHECK(c.status == 1);
    CHECK(c.out == "src/model/modal_model.cpp:2: model includes \"lever/io/detail/toml_input.hpp\" of the later "
                   "layer io\n");
  }
  SECTION("a header of a later layer in a public header fails") {
    write(root / "include/lever/estimation/x.hpp", "#include \"lever/report/report.hpp\"\n");
    const Checked c = check_includes(root, s.dir);
    CHECK(c.status == 1);
    CHECK(c.out.find("include/lever/estimation/x.hpp:1: estimation includes") == 0);
  }
  SECTION("a private header of another folder fails") {
    write(root / "src/report/json_writer.hpp", "#pragma once\n");
    write(root / "src/batch/x.cpp", "#include \"../report/json_writer.hpp\"\n");
    const Checked c = check_includes(root, s.dir);
    CHECK(c.status == 1);
    CHECK(c.out.find("src/batch/x.cpp:1: private header") == 0);
  }
  SECTION("two estimation modules that include each other fail, naming the includes of the cycle") {
    write(root / "include/lever/estimation/headline.hpp", "#pragma once\n#include \"lever/model/rocket.hpp\"\n");
    write(root / "src/estimation/headline.cpp", "#include \"lever/estimation/headline.hpp\"\n"
                                                 "#include \"lever/estimation/discrepancy.hpp\"\n");
    write(root / "include/lever/estimation/discrepancy.hpp", "#pragma once\n#include \"lever/estimation/headline.hpp\"\n");
    const Checked c = check_includes(root, s.dir);
    CHECK(c.status == 1);
    CHECK(c.out == "include/lever/estimation/discrepancy.hpp:2: estimation modules include each other in a cycle: "
                   "discrepancy -> headline -> discrepancy (include/lever/estimation/discrepancy.hpp:2, "
                   "src/estimation/headline.cpp:2)\n");
  }
  SECTION("a folder that is no layer fails") {
    write(root / "src/gui/x.cpp", "#include \"lever/errors.hpp\"\n");
    const Checked c = check_includes(root, s.dir);
    CHECK(c.status == 1);
    CHECK(c.out.find("src/gui/x.cpp:1: folder 'gui' is no layer") == 0);
  }
}
