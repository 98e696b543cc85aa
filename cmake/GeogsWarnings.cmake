# geogs_set_warnings(<target>): strict warnings for project code (never for third-party headers,
# which are included as SYSTEM).
function(geogs_set_warnings target)
  target_compile_options(${target} PRIVATE
    $<$<COMPILE_LANGUAGE:CXX>:-Wall -Wextra -Wpedantic -Wshadow=local -Wnon-virtual-dtor
                              -Wcast-align -Woverloaded-virtual -Wnull-dereference
                              -Wdouble-promotion -Wformat=2 -Wimplicit-fallthrough>)
  if(GEOGS_WERROR)
    target_compile_options(${target} PRIVATE $<$<COMPILE_LANGUAGE:CXX>:-Werror>)
  endif()
endfunction()
