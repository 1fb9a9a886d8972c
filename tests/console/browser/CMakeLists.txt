# console/browser: the console's pages in Debian's chromium against a real
# cvbar-trackd (console_browser_test.mjs). playwright-core comes from npm at
# the version package-lock.json pins, installed into build/console-browser-npm
# by the build (a part of ALL), never into the source tree; it drives the
# system's /usr/bin/chromium (scripts/setup installs it) and downloads no
# browser. Screenshots: build/test-artefacts/console/<page>.png.
include(${PROJECT_SOURCE_DIR}/server/console/web/npm_ci.cmake)
cvbar_npm_ci(cvbar_console_browser_npm ${CMAKE_CURRENT_SOURCE_DIR}
             ${CMAKE_BINARY_DIR}/console-browser-npm browser_npm_stamp)
add_custom_target(cvbar_console_browser_npm ALL DEPENDS ${browser_npm_stamp})

find_program(CVBAR_NODE node)
if(NOT CVBAR_NODE)
  set(CVBAR_NODE node)  # the test fails then, saying so: it is never skipped
endif()
add_test(NAME console/browser
         COMMAND ${CVBAR_NODE} ${CMAKE_CURRENT_SOURCE_DIR}/console_browser_test.mjs
                 --trackd $<TARGET_FILE:cvbar-trackd>
                 --npm ${CMAKE_BINARY_DIR}/console-browser-npm
                 --root ${CMAKE_BINARY_DIR}/console
                 --artefacts ${CMAKE_BINARY_DIR}/test-artefacts/console)
# A browser and a daemon: two cores' worth, and slow on CI's.
set_tests_properties(console/browser PROPERTIES TIMEOUT 600 PROCESSORS 2 LABELS console)
