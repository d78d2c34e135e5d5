# Included by consumer_test.cmake (MODE=examples) once the runtime and exo are installed in
# ${prefix}: builds tools/examples/minimal and tools/examples/crowd against the runtime alone,
# compiles two characters with the installed exo, and checks what the examples print.
#   minimal: every position it computes for an animation at a time is the one `exo pose CHAR.exo`
#            writes for the same animation and time (their OBJ `v` lines are identical: both write
#            the shortest form that reads back to the same float); an animated frame differs from
#            the rest pose.
#   crowd:   the instances' final positions (their checksum) are the same on 1 and 2 threads, it
#            writes one timing per frame, and the checksum depends on the frames run.
set(exo ${prefix}/bin/exo)
if(NOT EXISTS ${exo})
  message(FATAL_ERROR "the tools component installed no ${exo}")
endif()

foreach(example minimal crowd)
  set(build ${WORK_DIR}/${example}-build)
  file(REMOVE ${build}/CMakeCache.txt)
  run(COMMAND ${CMAKE_COMMAND} -S ${SOURCE_DIR}/tools/examples/${example} -B ${build} ${project_args})
  run(COMMAND ${CMAKE_COMMAND} --build ${build})
  check_link_line(${build} ${example})
  set(${example} ${build}/${example})
endforeach()

# The characters: exo rig init's automatic rig of each glTF, compiled.
set(assets ${WORK_DIR}/assets)
file(REMOVE_RECURSE ${assets})
file(MAKE_DIRECTORY ${assets})
foreach(character arm figure)
  file(COPY ${SOURCE_DIR}/assets/gltf/${character}.glb DESTINATION ${assets})
  run(COMMAND ${exo} rig init ${assets}/${character}.glb -o ${assets}/${character}.rig.json QUIET)
  run(COMMAND ${exo} rig compile ${assets}/${character}.rig.json -o ${assets}/${character}.exo QUIET)
endforeach()

# minimal against exo pose: arm.glb's three animations ("bend" LINEAR rotations, "step" STEP and
# "cubic" CUBICSPLINE translations) and figure.glb's walk, each at a time between keys.
foreach(case "arm;0;0.7" "arm;1;0.4" "arm;2;0.55" "figure;0;1.3")
  list(GET case 0 character)
  list(GET case 1 animation)
  list(GET case 2 time)
  set(tag ${character}-${animation}-${time})
  run(COMMAND ${minimal} ${assets}/${character}.exo ${animation} ${time} ${assets}/${tag}-minimal.obj OUTPUT out QUIET)
  if(NOT out MATCHES "^([0-9]+) vertices, animation ${animation} at ${time} s, checksum ([0-9a-f]+)\n")
    message(FATAL_ERROR "minimal ${tag}: unexpected output:\n${out}")
  endif()
  set(vertices ${CMAKE_MATCH_1})
  set(checksum_${tag} ${CMAKE_MATCH_2})
  run(COMMAND ${exo} pose ${assets}/${character}.exo --animation ${animation} --time ${time}
      -o ${assets}/${tag}-pose.obj QUIET)
  file(STRINGS ${assets}/${tag}-pose.obj expected REGEX "^v ")
  file(STRINGS ${assets}/${tag}-minimal.obj got REGEX "^v ")
  list(LENGTH expected expected_count)
  if(NOT expected_count EQUAL vertices OR expected_count LESS 100)
    message(FATAL_ERROR "minimal ${tag}: ${vertices} vertices, exo pose wrote ${expected_count}")
  endif()
  list(LENGTH got got_count)
  if(NOT got_count EQUAL expected_count)
    message(FATAL_ERROR "minimal ${tag}: wrote ${got_count} positions, exo pose ${expected_count}")
  endif()
  if(NOT got STREQUAL expected)
    math(EXPR last "${expected_count} - 1")
    foreach(i RANGE ${last})
      list(GET expected ${i} e)
      list(GET got ${i} g)
      if(NOT e STREQUAL g)
        message(FATAL_ERROR "minimal ${tag}: vertex ${i} is '${g}', exo pose wrote '${e}'")
      endif()
    endforeach()
  endif()
  message(STATUS "minimal ${tag}: ${vertices} positions equal exo pose's")
endforeach()
# No animation 9: the rest pose, which the bent arm is not.
run(COMMAND ${minimal} ${assets}/arm.exo 9 0 OUTPUT out QUIET)
if(NOT out MATCHES "checksum ([0-9a-f]+)\n" OR CMAKE_MATCH_1 STREQUAL checksum_arm-0-0.7)
  message(FATAL_ERROR "minimal: the rest pose has the bent arm's checksum:\n${out}")
endif()

# crowd: 1 and 2 threads give the same final positions, for both characters (the arm's instances
# play its three animations in turn).
foreach(character arm figure)
  foreach(threads 1 2)
    run(COMMAND ${crowd} ${assets}/${character}.exo 6 24 ${threads} ${assets}/${character}-${threads}.csv OUTPUT out QUIET)
    message(STATUS "crowd ${character}, ${threads} threads:\n${out}")
    if(NOT out MATCHES "ms per frame: min [0-9.]+ median [0-9.]+ max [0-9.]+\nchecksum ([0-9a-f]+)\n")
      message(FATAL_ERROR "crowd ${character} on ${threads} threads: unexpected output:\n${out}")
    endif()
    set(checksum_${threads} ${CMAKE_MATCH_1})
    file(STRINGS ${assets}/${character}-${threads}.csv rows)
    list(LENGTH rows row_count)
    list(GET rows 0 header)
    if(NOT row_count EQUAL 25 OR NOT header STREQUAL "frame,ms")
      message(FATAL_ERROR "crowd ${character}: ${row_count} rows in the timings, not a header and 24 frames")
    endif()
  endforeach()
  if(NOT checksum_1 STREQUAL checksum_2)
    message(FATAL_ERROR "crowd ${character}: the final positions differ on 1 (${checksum_1}) and 2 (${checksum_2}) threads")
  endif()
  # One frame fewer: other positions (the checksum is of the frame, not a constant).
  run(COMMAND ${crowd} ${assets}/${character}.exo 6 23 2 OUTPUT out QUIET)
  if(NOT out MATCHES "checksum ([0-9a-f]+)\n" OR CMAKE_MATCH_1 STREQUAL checksum_1)
    message(FATAL_ERROR "crowd ${character}: 23 frames end with the positions of 24:\n${out}")
  endif()
endforeach()
