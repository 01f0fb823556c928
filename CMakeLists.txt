cmake_minimum_required(VERSION 3.22)
project(lever_fit VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(LEVER_WERROR "Treat warnings as errors" OFF)
option(LEVER_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(LEVER_BUILD_TESTS "Build the test suite" ON)
option(LEVER_BUILD_BENCHMARKS "Build the Google Benchmark programs" ON)
option(LEVER_FUZZ "Build libFuzzer targets (needs clang)" OFF)
option(LEVER_BUILD_PYTHON "Build the leverfit Python module (pybind11) into build/python" ON)
option(LEVER_STATIC_DEPS "Link Ceres' dependencies (glog, gflags, SuiteSparse, LAPACK, BLAS) from Debian's static archives: fewer shared libraries to load at every command start" ON)
if(LEVER_SANITIZE OR LEVER_FUZZ)
  # The static archives only shorten the command start; the sanitizer and fuzz builds keep
  # Ceres' shared dependencies, the configuration their runtimes have been checked with.
  set(LEVER_STATIC_DEPS OFF CACHE BOOL "" FORCE)
endif()

# Every dependency comes from a Debian package (tools/setup-deps.sh installs them).
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(Ceres REQUIRED)
find_package(fmt REQUIRED)
find_package(CLI11 REQUIRED)
find_package(tomlplusplus REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(Boost 1.74 REQUIRED)
find_package(Threads REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(PLPLOT REQUIRED IMPORTED_TARGET plplot)

# Process start (docs/performance.md "Command start and report"): every shared library a tool
# needs costs each command its mapping and relocations before main().
#
# PLplot is not linked: report/plot_session dlopen()s it on the first figure, so only a run
# that draws loads PLplot and its freetype/png/qhull/ltdl chain. The soname to open is
# PLplot's own, read from the library at configure time.
find_library(LEVER_PLPLOT_LIBRARY NAMES plplot HINTS ${PLPLOT_LIBRARY_DIRS} REQUIRED)
execute_process(COMMAND objdump -p ${LEVER_PLPLOT_LIBRARY} OUTPUT_VARIABLE _lever_plplot_dyn ERROR_QUIET)
string(REGEX MATCH "SONAME +([^ \n]+)" _lever_plplot_soname "${_lever_plplot_dyn}")
if(CMAKE_MATCH_1)
  set(LEVER_PLPLOT_SONAME "${CMAKE_MATCH_1}")
else()
  get_filename_component(LEVER_PLPLOT_SONAME ${LEVER_PLPLOT_LIBRARY} NAME)
endif()
message(STATUS "PLplot is loaded on demand: ${LEVER_PLPLOT_SONAME}")
# Compile-only use of PLplot (plplot.h for the types and the function signatures).
add_library(lever_plplot_headers INTERFACE)
target_include_directories(lever_plplot_headers INTERFACE ${PLPLOT_INCLUDE_DIRS})

# Ceres: Debian ships libceres.a, whose link interface names the SHARED glog, gflags,
# SuiteSparse, LAPACK and BLAS libraries (about 20 with their own dependencies). Their static
# archives cut that to libunwind and libmetis for the executables. Every target that needs
# Ceres links lever_ceres, never Ceres::ceres next to it (two glog/gflags copies in one program
# abort on the duplicate flags).
add_library(lever_ceres INTERFACE)
get_target_property(_lever_ceres_includes Ceres::ceres INTERFACE_INCLUDE_DIRECTORIES)
set(_lever_ceres_static "")
if(LEVER_STATIC_DEPS)
  get_target_property(_lever_ceres_lib Ceres::ceres IMPORTED_LOCATION_RELEASE)
  foreach(_lib glog gflags spqr cholmod amd camd ccolamd colamd suitesparseconfig cxsparse lapack f77blas cblas atlas)
    find_library(LEVER_STATIC_${_lib} NAMES lib${_lib}.a)
    if(NOT LEVER_STATIC_${_lib})
      message(STATUS "No static lib${_lib}.a: Ceres' shared dependencies are linked")
      set(_lever_ceres_static "")
      break()
    endif()
    list(APPEND _lever_ceres_static ${LEVER_STATIC_${_lib}})
  endforeach()
  # Fortran runtime of LAPACK/ATLAS and OpenMP from GCC's static archives too; glog's stack
  # traces need libunwind and CHOLMOD METIS, which Debian ships shared only.
  find_library(LEVER_UNWIND_LIBRARY NAMES libunwind.so.8 unwind)
  find_library(LEVER_METIS_LIBRARY NAMES libmetis.so.5 metis)
  if(NOT _lever_ceres_lib OR NOT LEVER_UNWIND_LIBRARY OR NOT LEVER_METIS_LIBRARY)
    set(_lever_ceres_static "")
  endif()
endif()
if(_lever_ceres_static)
  # Debian's static archives are built for executables (libgflags.a, GCC's libgfortran.a and
  # libgomp.a are not position independent): an executable takes them, a shared object (the
  # Python module) keeps Ceres' shared dependencies.
  set(_lever_exe "$<STREQUAL:$<TARGET_PROPERTY:TYPE>,EXECUTABLE>")
  foreach(_lib ${_lever_ceres_lib} ${_lever_ceres_static} ${LEVER_UNWIND_LIBRARY} ${LEVER_METIS_LIBRARY}
          -l:libgfortran.a -l:libquadmath.a -l:libgomp.a)
    target_link_libraries(lever_ceres INTERFACE "$<${_lever_exe}:${_lib}>")
  endforeach()
  target_link_libraries(lever_ceres INTERFACE "$<$<NOT:${_lever_exe}>:Ceres::ceres>" Threads::Threads Eigen3::Eigen)
  target_include_directories(lever_ceres INTERFACE ${_lever_ceres_includes})
  message(STATUS "Ceres with static glog/gflags/SuiteSparse/LAPACK/BLAS (executables)")
else()
  target_link_libraries(lever_ceres INTERFACE Ceres::ceres)
endif()

# fmt: Debian ships only libfmt.so; its compiled part (src/common/fmt_format.cpp, fmt's
# format.cc) is built into the core instead, so no command loads libfmt.so. Same headers and
# FMT_SHARED define as fmt::fmt (visibility only), so the objects are those of fmt::fmt users.
add_library(lever_fmt INTERFACE)
target_include_directories(lever_fmt INTERFACE $<TARGET_PROPERTY:fmt::fmt,INTERFACE_INCLUDE_DIRECTORIES>)
target_compile_definitions(lever_fmt INTERFACE FMT_SHARED)

add_library(lever_warnings INTERFACE)
target_compile_options(lever_warnings INTERFACE -Wall -Wextra -Wpedantic)
if(LEVER_WERROR)
  target_compile_options(lever_warnings INTERFACE -Werror)
endif()
if(LEVER_SANITIZE OR LEVER_FUZZ)
  # Eigen stops trusting glibc's 16-byte aligned malloc under __SANITIZE_ADDRESS__ and then
  # offsets its own allocations; Debian's libceres is built without ASan and frees such
  # Eigen storage with plain free() (e.g. in Covariance::GetCovarianceBlockInTangentSpace),
  # which ASan reports as a bad free. Keep Eigen's allocator the same on both sides.
  add_compile_definitions(EIGEN_MALLOC_ALREADY_ALIGNED=1)
endif()
if(LEVER_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()
if(LEVER_FUZZ)
  # The library needs coverage instrumentation as well, or libFuzzer cannot see into the
  # parser it is fuzzing; UBSan must abort so that its reports count as findings.
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=undefined
                      -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()

# An effect whose physics is its own lives in src/model/effects/ (docs/diagnose.md "Adding an
# effect"): a new file there is built without a line here.
file(GLOB LEVER_EFFECT_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/src/model/effects/*.cpp)
# The library in layers (docs/architecture.md). Each folder of src/ is one layer; a layer
# may include the headers of the layers listed before it, never after.
set(LEVER_CORE_SOURCES
  src/common/fmt_format.cpp
  src/common/errors.cpp
  src/common/error_status.cpp
  src/common/quote.cpp
  src/common/nearest_word.cpp
  src/model/rocket.cpp
  src/model/rocket_factors.cpp
  src/model/two_body.cpp
  src/model/nonlinear_sim.cpp
  src/model/beam_modes.cpp
  src/model/modal_model.cpp
  src/model/effect_catalog.cpp
  src/model/effects.cpp
  src/model/effects_integrators.cpp
  src/io/toml_input.cpp
  src/io/toml_guard.cpp
  src/io/rocket_file.cpp
  src/io/rocket_writer.cpp
  src/io/beam_file.cpp
  src/io/lever_csv.cpp
  src/io/atomic_file.cpp
  src/io/file.cpp
  src/io/quality.cpp
  src/estimation/fit.cpp
  src/estimation/fit_inputs.cpp
  src/estimation/graphical.cpp
  src/estimation/residual_tests.cpp
  src/estimation/stats.cpp
  src/estimation/goal.cpp
  src/estimation/extended_fit.cpp
  src/estimation/diagnosis.cpp
  src/estimation/discrepancy.cpp
  src/estimation/detection.cpp
  src/estimation/mallaunch.cpp
  src/estimation/headline.cpp
  src/estimation/linearisation.cpp
  src/estimation/nonlinear_fit.cpp
  src/estimation/plan.cpp
  src/estimation/tolerance.cpp
  src/estimation/validation.cpp
  src/estimation/plausibility.cpp
  src/report/flight.cpp
  src/report/report.cpp
  src/report/goal_text.cpp
  src/report/whiteness_text.cpp
  src/report/report_table.cpp
  src/report/report_json.cpp
  src/report/quality_report.cpp
  src/report/residuals_csv.cpp
  src/report/plot.cpp
  src/report/diagnosis_report.cpp
  src/report/plan_report.cpp
  src/report/plot_plan.cpp
  src/report/plot_diagnose.cpp
  src/report/plot_histogram.cpp
  src/report/plot_factors.cpp
  src/report/plot_session.cpp
  src/report/plot_draw.cpp
  src/report/html_page.cpp
  src/report/html_fit.cpp
  src/report/html_diagnose.cpp
  src/report/html_plan.cpp
  src/sim/simulate.cpp
)
# The batch layer (work list, one flight, journal and rebuild, runs, merge; threads: std::thread).
set(LEVER_BATCH_SOURCES
  src/batch/work_list.cpp
  src/batch/summary.cpp
  src/batch/flight.cpp
  src/batch/store.cpp
  src/batch/completeness.cpp
  src/batch/progress.cpp
  src/batch/parallel.cpp
  src/batch/failure_report.cpp
  src/batch/run.cpp
  src/batch/merge.cpp
  src/batch/archive_page.cpp
)
# The front ends: the command-line glue (the only user of CLI11).
set(LEVER_APP_SOURCES
  src/app/cli_args.cpp
  src/app/cli_fit.cpp
  src/app/cli_batch.cpp
  src/app/cli_diagnose.cpp
  src/app/cli_plan.cpp
  src/app/cli_pool.cpp
  src/app/exit_status.cpp
)
add_library(lever_core STATIC ${LEVER_CORE_SOURCES} ${LEVER_EFFECT_SOURCES})
target_include_directories(lever_core PUBLIC ${PROJECT_SOURCE_DIR}/include)
target_link_libraries(lever_core
  PUBLIC Eigen3::Eigen lever_fmt nlohmann_json::nlohmann_json
  PRIVATE lever_warnings lever_ceres Boost::headers lever_plplot_headers Threads::Threads ${CMAKE_DL_LIBS})
# toml++ header-only (its default without TOML_HEADER_ONLY=0): no libtomlplusplus.so to load.
target_include_directories(lever_core PRIVATE $<TARGET_PROPERTY:tomlplusplus::tomlplusplus,INTERFACE_INCLUDE_DIRECTORIES>)
target_compile_definitions(lever_core PRIVATE LEVER_PLPLOT_SONAME="${LEVER_PLPLOT_SONAME}")
# The version a page names as its maker (report/html.hpp).
set_property(SOURCE src/report/html_page.cpp APPEND PROPERTY COMPILE_DEFINITIONS LEVER_VERSION="${PROJECT_VERSION}")
set_target_properties(lever_core PROPERTIES POSITION_INDEPENDENT_CODE ON)

add_library(lever_batch STATIC ${LEVER_BATCH_SOURCES})
target_link_libraries(lever_batch
  PUBLIC lever_core
  PRIVATE lever_warnings Threads::Threads)

# The pool layer (after batch): one Ceres problem over an archive for the shared rocket factors.
set(LEVER_POOL_SOURCES
  src/pool/pool_problem.cpp
  src/pool/pool.cpp
  src/pool/pool_archive.cpp
  src/pool/pool_report.cpp
)
add_library(lever_pool STATIC ${LEVER_POOL_SOURCES})
target_link_libraries(lever_pool
  PUBLIC lever_batch lever_core
  PRIVATE lever_warnings lever_ceres)
# The Python module links the pool (leverfit.pool), and with it batch's archive walk.
set_target_properties(lever_pool lever_batch PROPERTIES POSITION_INDEPENDENT_CODE ON)

add_library(lever_app STATIC ${LEVER_APP_SOURCES})
target_link_libraries(lever_app
  PUBLIC lever_pool lever_batch lever_core
  PRIVATE lever_warnings CLI11::CLI11 Threads::Threads Boost::headers)
# Old name kept for the tests and benchmarks that link "everything".
add_library(lever INTERFACE)
target_link_libraries(lever INTERFACE lever_app lever_pool lever_batch lever_core)

# One executable per user-facing job; each only parses arguments and calls the library.
file(GLOB LEVER_TOOLS CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/tools/*.cpp)
foreach(tool_src ${LEVER_TOOLS})
  get_filename_component(tool_name ${tool_src} NAME_WE)
  add_executable(${tool_name} ${tool_src})
  set(LEVER_TOOL_UNWINDER "")
  if(NOT LEVER_SANITIZE AND NOT LEVER_FUZZ)
    # libgcc's unwinder first on the link line, ahead of the libunwind.so the static glog pulls in.
    set(LEVER_TOOL_UNWINDER -Wl,--push-state,-Bstatic gcc_eh -Wl,--pop-state)
  endif()
  target_link_libraries(${tool_name} PRIVATE ${LEVER_TOOL_UNWINDER} lever lever_warnings CLI11::CLI11)
  if(NOT LEVER_SANITIZE AND NOT LEVER_FUZZ)
    # libstdc++ linked in: its relocations were ~1.5 ms of every command start (the sanitizer
    # builds keep the shared one, whose operator new the sanitizers interpose). libgcc too:
    # otherwise __cxa_throw binds _Unwind_RaiseException to libunwind.so (needed by the static
    # glog and loaded first), whose setcontext-based unwinding reads below the stack pointer
    # (valgrind memcheck: "Invalid read", tools/memcheck.sh) on every thrown error.
    target_link_options(${tool_name} PRIVATE -static-libstdc++ -static-libgcc -Wl,--undefined=_Unwind_RaiseException
                        -Wl,--undefined=_Unwind_Resume)
  endif()
endforeach()

if(LEVER_BUILD_TESTS)
  enable_testing()
  find_package(Catch2 2 REQUIRED)
  include(Catch)
  file(GLOB LEVER_TEST_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/tests/*.cpp)
  add_executable(lever_tests ${LEVER_TEST_SOURCES})
  # Catch2's main pulls in <regex>, in which GCC 12 with ASan at -O2 reports false
  # -Wmaybe-uninitialized positives; our own sources keep the warning.
  set_source_files_properties(${PROJECT_SOURCE_DIR}/tests/main.cpp PROPERTIES COMPILE_OPTIONS -Wno-maybe-uninitialized)
  target_link_libraries(lever_tests PRIVATE lever lever_warnings Catch2::Catch2 Boost::headers)
  target_compile_definitions(lever_tests PRIVATE
    LEVER_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    LEVER_BINARY_DIR="${PROJECT_BINARY_DIR}")
  # The command-line tests run the real executables.
  foreach(tool_src ${LEVER_TOOLS})
    get_filename_component(tool_name ${tool_src} NAME_WE)
    add_dependencies(lever_tests ${tool_name})
  endforeach()
  if(LEVER_SANITIZE)
    # Long statistical matrices are tagged [slow] and run in the Release build only: under
    # the sanitizers they would take most of CI's time and test nothing new about memory.
    # "~[.]" keeps the hidden cases (run by hand) out too: an exclusion alone selects them.
    catch_discover_tests(lever_tests TEST_SPEC "~[slow]~[.]" EXTRA_ARGS --warn NoTests
                         WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
  else()
    catch_discover_tests(lever_tests EXTRA_ARGS --warn NoTests WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
  endif()
  # The HTML pages opened in headless Chromium (tools/browser_check.py, docs/html.md): Release
  # only, the sanitizers add nothing to what a browser sees of a page.
  if(NOT LEVER_SANITIZE AND NOT LEVER_FUZZ)
    find_program(LEVER_CHROMIUM chromium)
    if(LEVER_CHROMIUM AND EXISTS /usr/bin/python3)
      add_test(NAME browser_check COMMAND /usr/bin/python3 ${PROJECT_SOURCE_DIR}/tools/browser_check.py ${PROJECT_BINARY_DIR})
      set_tests_properties(browser_check PROPERTIES WORKING_DIRECTORY ${PROJECT_SOURCE_DIR} TIMEOUT 600)
    else()
      message(STATUS "No chromium: the browser check of the HTML pages is not registered (tools/setup-deps.sh)")
    endif()
  endif()
  # --warn NoTests: a case whose name ctest cannot pass whole (a ';' splits it, CMake's list
  # separator) matches nothing and would pass without running; with it, it fails instead.
endif()

if(LEVER_BUILD_BENCHMARKS)
  find_package(benchmark REQUIRED)
  file(GLOB LEVER_BENCH_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/tests/bench/*.cpp)
  foreach(bench_src ${LEVER_BENCH_SOURCES})
    get_filename_component(bench_name ${bench_src} NAME_WE)
    add_executable(${bench_name} ${bench_src})
    target_link_libraries(${bench_name} PRIVATE lever lever_warnings benchmark::benchmark lever_ceres)
    target_compile_definitions(${bench_name} PRIVATE LEVER_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
      LEVER_BINARY_DIR="${PROJECT_BINARY_DIR}")
  endforeach()
endif()

# The Python module `leverfit` (docs/python.md), built into <build>/python so that
# PYTHONPATH=<build>/python imports it; not in the sanitizer and fuzz builds, whose runtimes
# a plain Python interpreter does not load.
if(LEVER_BUILD_PYTHON AND NOT LEVER_SANITIZE AND NOT LEVER_FUZZ)
  # `python3` on PATH may be a pyenv shim without numpy; Debian's interpreter has
  # python3-numpy, -pytest and -matplotlib (tools/setup-deps.sh).
  if(NOT DEFINED Python3_EXECUTABLE AND EXISTS /usr/bin/python3)
    set(Python3_EXECUTABLE /usr/bin/python3)
  endif()
  find_package(Python3 REQUIRED COMPONENTS Interpreter Development.Module)
  set(PYBIND11_FINDPYTHON ON)
  find_package(pybind11 CONFIG REQUIRED)
  # NO_EXTRAS: no LTO (slow with GCC, and the static libraries are not LTO objects).
  pybind11_add_module(leverfit NO_EXTRAS src/python/leverfit_module.cpp src/python/record_from_arrays.cpp)
  # diagnose's JSON and table views live in the app layer; the module links it, so it must
  # be position independent like the core (set for the installed library too).
  set_target_properties(lever_app PROPERTIES POSITION_INDEPENDENT_CODE ON)
  target_link_libraries(leverfit PRIVATE lever_app lever_core lever_warnings)
  # leverfit.__version__: the project version, the one source of it (setup.py reads it too).
  target_compile_definitions(leverfit PRIVATE LEVER_VERSION="${PROJECT_VERSION}")
  set_target_properties(leverfit PROPERTIES LIBRARY_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/python)
  set(LEVER_PYTHON_INSTALL_DIR "lib/python${Python3_VERSION_MAJOR}.${Python3_VERSION_MINOR}/dist-packages"
      CACHE STRING "Where `cmake --install` puts the leverfit module, relative to the prefix")
  install(TARGETS leverfit LIBRARY DESTINATION ${LEVER_PYTHON_INSTALL_DIR})
  if(LEVER_BUILD_TESTS)
    # pytest's exit status 5 (no test collected) is non-zero, so ctest counts it as a failure.
    add_test(NAME python_leverfit
             COMMAND ${Python3_EXECUTABLE} -m pytest -q -p no:cacheprovider ${PROJECT_SOURCE_DIR}/tests/python)
    set_tests_properties(python_leverfit PROPERTIES
      WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}
      ENVIRONMENT "PYTHONPATH=${PROJECT_BINARY_DIR}/python;LEVER_BINARY_DIR=${PROJECT_BINARY_DIR};MPLBACKEND=Agg")
  endif()
endif()
# `cmake --install build [--prefix DIR]`: the command-line tools (and the module above), and,
# outside the sanitizer and fuzz builds, the C++ package: headers, liblever.so, CMake config.
install(TARGETS lever-fit lever-sim RUNTIME DESTINATION bin)
if(NOT LEVER_SANITIZE AND NOT LEVER_FUZZ)
  include(cmake/lever-install.cmake)
endif()

if(LEVER_FUZZ)
  set(LEVER_FUZZ_APP_TARGETS fuzz_manifest)
  file(GLOB LEVER_FUZZ_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/tests/fuzz/*.cpp)
  foreach(fuzz_src ${LEVER_FUZZ_SOURCES})
    get_filename_component(fuzz_name ${fuzz_src} NAME_WE)
    add_executable(${fuzz_name} ${fuzz_src})
    target_compile_options(${fuzz_name} PRIVATE -fsanitize=fuzzer,address,undefined)
    target_link_options(${fuzz_name} PRIVATE -fsanitize=fuzzer,address,undefined)
    # The parsers and the numbers are in the core; only the batch manifest needs the app
    # layer, and leaving it out of the others saves CI the sanitized build of batch.cpp
    # when no target needs it.
    if(fuzz_name IN_LIST LEVER_FUZZ_APP_TARGETS)
      target_link_libraries(${fuzz_name} PRIVATE lever lever_warnings)
    else()
      target_link_libraries(${fuzz_name} PRIVATE lever_core lever_warnings)
    endif()
  endforeach()
endif()
