# ctest driver: configure, generate and build tests/cmake/subdirectory_consumer, a project that
# embeds gbec with add_subdirectory. Its configure step fails if gbec's tests, benchmarks or Python
# extension default to on there, or if the executable's link line names a target that does not
# resolve; the build compiles the consumer's source against gbec::gbec's usage requirements (the
# library itself is compiled, linked and run by the other tests).
set(work ${GBEC_BINARY_DIR}/subdirectory-consumer-test)
file(REMOVE_RECURSE ${work})

function(run_step)
  execute_process(COMMAND ${ARGN} RESULT_VARIABLE rc)
  if(NOT rc EQUAL 0)
    message(FATAL_ERROR "subdirectory consumer test step failed (${rc}): ${ARGN}")
  endif()
endfunction()

run_step(${CMAKE_COMMAND} -S ${GBEC_SOURCE_DIR}/tests/cmake/subdirectory_consumer -B ${work}
  -G ${GBEC_GENERATOR} -DCMAKE_BUILD_TYPE=Debug -DCMAKE_CXX_FLAGS_DEBUG=-O0
  -DGBEC_SOURCE_DIR=${GBEC_SOURCE_DIR})
run_step(${CMAKE_COMMAND} --build ${work} --target gbec_consumer_object)
