# geogs_set_warnings(<target>): strict warnings for project code (never for third-party headers,
# which are included as SYSTEM).
function(geogs_set_warnings target)
  target_compile_options(${target} PRIVATE
    $<$<COMPILE_LANGUAGE:CXX>:-Wall -Wextra -Wpedantic -Wnon-virtual-dtor
                              -Wcast-align -Woverloaded-virtual -Wnull-dereference
                              -Wdouble-promotion -Wformat=2 -Wimplicit-fallthrough>
    # GCC only: clang has no -Wshadow=local (the scripts/fuzz.sh build uses clang)
    $<$<AND:$<COMPILE_LANGUAGE:CXX>,$<CXX_COMPILER_ID:GNU>>:-Wshadow=local>)
  if(GEOGS_WERROR)
    target_compile_options(${target} PRIVATE $<$<COMPILE_LANGUAGE:CXX>:-Werror>)
  endif()
endfunction()
