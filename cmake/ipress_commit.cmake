# Run at every build (cmake -P): writes OUT (#define IPRESS_BUILD_COMMIT "...") from `git describe`
# of SOURCE_DIR ("unknown" outside a git checkout, "-dirty" with uncommitted changes), rewriting the
# file only when the text changes, so that only version.cpp recompiles when the commit moves.
execute_process(COMMAND git -C "${SOURCE_DIR}" describe --always --dirty --abbrev=12
                OUTPUT_VARIABLE commit OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET RESULT_VARIABLE rc)
if(NOT rc EQUAL 0 OR commit STREQUAL "")
  set(commit "unknown")
endif()
set(text "#pragma once\n// Generated at build time by cmake/ipress_commit.cmake.\n#define IPRESS_BUILD_COMMIT \"${commit}\"\n")
if(EXISTS "${OUT}")
  file(READ "${OUT}" old)
else()
  set(old "")
endif()
if(NOT old STREQUAL text)
  file(WRITE "${OUT}" "${text}")
endif()
