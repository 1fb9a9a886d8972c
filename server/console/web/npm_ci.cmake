# cvbar_npm_ci(NAME DIR OUT STAMP_VAR): `npm ci` of the package.json and
# package-lock.json in DIR, run in the build folder OUT (never in the source
# tree), again only when the lock changes. Sets STAMP_VAR to a file that the
# rules needing OUT/node_modules depend on. Without npm the build fails with
# a line saying what to install (scripts/setup installs nodejs and npm);
# configuring still works, so a build that needs no console is not stopped.
# Scripts of packages are never run (--ignore-scripts): nothing downloads a
# browser or a binary at install time.
include_guard(GLOBAL)
find_program(CVBAR_NPM npm)

function(cvbar_npm_ci NAME DIR OUT STAMP_VAR)
  set(stamp ${OUT}/node_modules/.cvbar-npm-ci.stamp)
  if(CVBAR_NPM)
    add_custom_command(
      OUTPUT ${stamp}
      COMMAND ${CMAKE_COMMAND} -E make_directory ${OUT}
      COMMAND ${CMAKE_COMMAND} -E copy ${DIR}/package.json ${DIR}/package-lock.json ${OUT}
      COMMAND ${CVBAR_NPM} ci --no-audit --no-fund --ignore-scripts --loglevel=error
      COMMAND ${CMAKE_COMMAND} -E touch ${stamp}
      WORKING_DIRECTORY ${OUT}
      DEPENDS ${DIR}/package.json ${DIR}/package-lock.json
      COMMENT "npm ci: ${NAME} (${OUT})"
      VERBATIM)
  else()
    add_custom_command(
      OUTPUT ${stamp}
      COMMAND ${CMAKE_COMMAND} -E echo
              "${NAME}: npm not found; install nodejs and npm (scripts/setup) and configure again"
      COMMAND ${CMAKE_COMMAND} -E false
      VERBATIM)
  endif()
  set(${STAMP_VAR} ${stamp} PARENT_SCOPE)
endfunction()
