# The console's pages in the build tree, build/console/ (what the daemon
# serves from a build; installed to share/cvbar/console): the files of
# server/console/static, and in vendor/ the JavaScript libraries they use,
# from npm at the versions package-lock.json pins (three, uPlot), each with
# its licence beside it. No CDN: the console works without the internet.
include(GNUInstallDirs)
include(${CMAKE_CURRENT_SOURCE_DIR}/npm_ci.cmake)

set(console_dir ${CMAKE_BINARY_DIR}/console)
set(npm_dir ${CMAKE_BINARY_DIR}/console-npm)
cvbar_npm_ci(cvbar_console_static ${CMAKE_CURRENT_SOURCE_DIR} ${npm_dir} npm_stamp)

# three.module.js imports ./three.core.js since three r171; OrbitControls
# imports 'three', which the pages' import map points at vendor/three.module.js.
set(modules ${npm_dir}/node_modules)
set(vendor_files
    ${modules}/three/build/three.module.js ${modules}/three/build/three.core.js
    ${modules}/three/examples/jsm/controls/OrbitControls.js
    ${modules}/uplot/dist/uPlot.iife.min.js ${modules}/uplot/dist/uPlot.min.css)
set(vendor_outputs)
foreach(f ${vendor_files})
  get_filename_component(name ${f} NAME)
  list(APPEND vendor_outputs ${console_dir}/vendor/${name})
endforeach()
list(APPEND vendor_outputs ${console_dir}/vendor/LICENSE.three ${console_dir}/vendor/LICENSE.uplot)
add_custom_command(
  OUTPUT ${vendor_outputs}
  COMMAND ${CMAKE_COMMAND} -E make_directory ${console_dir}/vendor
  COMMAND ${CMAKE_COMMAND} -E copy ${vendor_files} ${console_dir}/vendor
  COMMAND ${CMAKE_COMMAND} -E copy ${modules}/three/LICENSE ${console_dir}/vendor/LICENSE.three
  COMMAND ${CMAKE_COMMAND} -E copy ${modules}/uplot/LICENSE ${console_dir}/vendor/LICENSE.uplot
  DEPENDS ${npm_stamp}
  COMMENT "console: vendor libraries into ${console_dir}/vendor"
  VERBATIM)

# One copy rule per static file, so an edited page is copied again.
file(GLOB_RECURSE static_files CONFIGURE_DEPENDS RELATIVE ${CMAKE_CURRENT_SOURCE_DIR}/../static
     ${CMAKE_CURRENT_SOURCE_DIR}/../static/*)
set(static_outputs)
foreach(rel ${static_files})
  set(src ${CMAKE_CURRENT_SOURCE_DIR}/../static/${rel})
  add_custom_command(
    OUTPUT ${console_dir}/${rel}
    COMMAND ${CMAKE_COMMAND} -E copy_if_different ${src} ${console_dir}/${rel}
    DEPENDS ${src}
    VERBATIM)
  list(APPEND static_outputs ${console_dir}/${rel})
endforeach()

add_custom_target(cvbar_console_static ALL DEPENDS ${static_outputs} ${vendor_outputs})
install(DIRECTORY ${console_dir}/ DESTINATION ${CMAKE_INSTALL_DATADIR}/cvbar/console
        COMPONENT trackd)
