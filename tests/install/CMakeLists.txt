# The install tree and the Debian packages (scripts/cmake/CvbarInstall.cmake),
# checked from a staged install: both need the whole build (ctest after
# `cmake --build build`). cpack costs some seconds, so it is its own test.
add_test(NAME install/staged
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/staged_install.sh ${CMAKE_BINARY_DIR}
                 ${CMAKE_INSTALL_PREFIX} ${CVBAR_CONFIG_DIR} ${CVBAR_INSTALL_PYTHONDIR})
add_test(NAME install/package
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/package.sh ${CMAKE_BINARY_DIR} ${CVBAR_CONFIG_DIR})
# Both write build/install_manifest.txt: one at a time.
set_tests_properties(install/staged install/package PROPERTIES TIMEOUT 120 LABELS install
                     RESOURCE_LOCK cvbar_install)
