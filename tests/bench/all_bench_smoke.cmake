# Smoke test of `fadelink bench all --quick` (bench/src/all_bench.cc), run by CTest as
#   cmake -DFADELINK=<binary> -DOUT=<dir> -DBUDGET=<s> -P all_bench_smoke.cmake
# Checks that no suite fails, that the run exits 0 (1 when a suite only overran its time) and
# writes results.jsonl and report.md, and that both carry the bandwidth relation (the paper's
# ordering checked per dataset shape). Figures are not asserted.
# With -DFAILING=<verdict> and -DARGS=<bench all options>: a run that must fail instead, exiting
# non-zero with report.md's verdict line naming the failed suite and why.
cmake_policy(VERSION 3.25)
file(REMOVE_RECURSE "${OUT}")
if(DEFINED FAILING)
  separate_arguments(args UNIX_COMMAND "${ARGS}")
  execute_process(COMMAND "${FADELINK}" bench all ${args} --out "${OUT}"
    RESULT_VARIABLE rc ERROR_VARIABLE err)
  if(rc EQUAL 0)
    message(FATAL_ERROR "fadelink bench all ${ARGS} exited 0 but must fail:\n${err}")
  endif()
  file(STRINGS "${OUT}/report.md" verdict REGEX "^- Verdict: ")
  if(NOT verdict MATCHES "${FAILING}")
    message(FATAL_ERROR "report.md's verdict '${verdict}' does not match '${FAILING}'")
  endif()
  message(STATUS "bench all ${ARGS}: exit ${rc}, ${verdict}")
  return()
endif()
execute_process(
  COMMAND "${FADELINK}" bench all --quick --budget "${BUDGET}" --out "${OUT}"
  RESULT_VARIABLE rc
  ERROR_VARIABLE err)
# A suite that fails (exit code, signal), is missing or has no --json fails the test. One that
# overruns its share of the budget is tolerated: that is the machine's speed (a loaded CI runner,
# a sanitizer build), which tests do not assert; bench all still exits 1 for it.
file(READ "${OUT}/report.md" report)
string(REPLACE ";" "," report "${report}")  # details hold ';', CMake's list separator
string(REGEX MATCH "## Suites\n\n[^#]*" suites "${report}")
string(REGEX MATCHALL "\n\\| [a-z]+ \\| [^\n]*" rows "${suites}")
set(timeouts "")
foreach(row IN LISTS rows)
  string(STRIP "${row}" row)
  string(REGEX MATCH "^\\| ([a-z]+) \\| ([^|]+) \\|" _ "${row}")
  set(suite "${CMAKE_MATCH_1}")
  string(STRIP "${CMAKE_MATCH_2}" status)
  if(suite STREQUAL "suite")  # the header
    continue()
  elseif(status STREQUAL "timeout")
    list(APPEND timeouts ${suite})
  elseif(NOT status MATCHES "^(ok|skipped)$")
    message(FATAL_ERROR "bench all --quick: suite ${suite} ${status}: ${row}\n${err}")
  endif()
endforeach()
if(timeouts)
  message(STATUS "bench all --quick: tolerated timeouts of ${timeouts} (budget ${BUDGET} s)")
  set(expected_rc 1)
else()
  set(expected_rc 0)
endif()
if(NOT rc EQUAL expected_rc)
  message(FATAL_ERROR "fadelink bench all --quick exited with ${rc}, expected ${expected_rc}:\n${err}")
endif()
foreach(f results.jsonl report.md bandwidth.csv)
  if(NOT EXISTS "${OUT}/${f}")
    message(FATAL_ERROR "bench all wrote no ${f} in ${OUT}:\n${err}")
  endif()
endforeach()
file(READ "${OUT}/report.md" report)
foreach(needle "## Bandwidth relation" "| link |" "| Early > 28 Mbit/s |" "| CoSDH = FadeLead |"
        "| FadeLead > Late |" "## Suites")
  string(FIND "${report}" "${needle}" at)
  if(at EQUAL -1)
    message(FATAL_ERROR "report.md lacks '${needle}'")
  endif()
endforeach()
file(STRINGS "${OUT}/results.jsonl" relations REGEX "\"kind\":\"relation\"")
list(LENGTH relations n)
# 3 dataset shapes x 3 ratios x 10 links of the chain.
if(NOT n EQUAL 90)
  message(FATAL_ERROR "results.jsonl holds ${n} relation records, expected 90")
endif()
file(STRINGS "${OUT}/results.jsonl" floor REGEX "\"kind\":\"memory_floor\"")
if(NOT floor)
  message(FATAL_ERROR "results.jsonl has no memory_floor record")
endif()
message(STATUS "bench all --quick: ${n} relation records, report ${OUT}/report.md")
