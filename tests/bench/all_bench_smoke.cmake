# Smoke test of `fadelink bench all --quick` (bench/src/all_bench.cc), run by CTest as
#   cmake -DFADELINK=<binary> -DOUT=<dir> -DBUDGET=<s> -P all_bench_smoke.cmake
# Checks that the run exits 0 and writes results.jsonl and report.md and that both carry the
# bandwidth relation (the paper's ordering checked per dataset shape). Figures are not asserted.
# With -DFAILING=<verdict> and -DARGS=<bench all options>: a run that must fail instead, exiting
# non-zero with report.md's verdict line naming the failed suite and why.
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
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "fadelink bench all --quick exited with ${rc}:\n${err}")
endif()
file(STRINGS "${OUT}/report.md" verdict REGEX "^- Verdict: ")
if(NOT verdict STREQUAL "- Verdict: every suite passed")
  message(FATAL_ERROR "report.md: '${verdict}'")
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
