# Install rules and the Debian packages (CPack), one package per role:
#
#   cvbar-trackd   the daemon, its system unit, sysusers entry and
#                  /etc/cvbar/trackd.yaml (a conffile)     -> the capture PC
#   cvbar-render   cvbar-render, cvbar-brick, the SPIR-V shaders and the
#                  per-display user unit                   -> the display machines
#   cvbar-tools    cvbar-pose and cvbar-calib              -> anywhere
#   python3-cvbar  the Python client and its generated cvbar_proto
#                  (Architecture: all)
#
# One package per role because the machines differ: the capture PC needs no
# Vulkan and the display machines no V4L2, Ceres or daemon user, and
# dpkg-shlibdeps then gives each package exactly its own libraries.
#
# The docs (every README and deploy.md) install under share/doc/cvbar in
# their source tree's layout, so their relative links hold; each goes with
# the package of its folder. Paths follow GNUInstallDirs: with the default
# prefix /usr (set in the top-level CMakeLists.txt) the config folder is
# /etc/cvbar, the Python module goes to Debian's /usr/lib/python3/dist-packages
# and the units to /usr/lib/systemd. The unit files are configured with these
# absolute paths, so give the prefix at configure time
# (-DCMAKE_INSTALL_PREFIX), not `cmake --install --prefix`.
#
#   cmake --build build && DESTDIR=/tmp/stage cmake --install build
#   cd build && cpack            # build/packages/*.deb (needs dpkg-dev)
include(GNUInstallDirs)

# Debian's python3 path for every version (not the multiarch libdir).
set(CVBAR_INSTALL_PYTHONDIR "lib/python3/dist-packages" CACHE STRING
    "where the Python module goes, relative to the prefix")
set(CVBAR_CONFIG_DIR "${CMAKE_INSTALL_FULL_SYSCONFDIR}/cvbar")
set(CVBAR_DOC_DIR "${CMAKE_INSTALL_FULL_DATADIR}/doc/cvbar")
set(CVBAR_SYSTEMD_SYSTEM_DIR "${CMAKE_INSTALL_PREFIX}/lib/systemd/system")
set(CVBAR_SYSTEMD_USER_DIR "${CMAKE_INSTALL_PREFIX}/lib/systemd/user")
set(CVBAR_SYSUSERS_DIR "${CMAKE_INSTALL_PREFIX}/lib/sysusers.d")

# Binaries.
install(TARGETS cvbar-trackd RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR} COMPONENT trackd)
install(TARGETS cvbar-render cvbar-brick RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR}
        COMPONENT render)
install(TARGETS cvbar-pose cvbar-calib RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR}
        COMPONENT tools)

# SPIR-V: where ShaderDir() (client/gpu/compute_pipeline.h) looks from
# PREFIX/bin.
get_property(_cvbar_spirv GLOBAL PROPERTY CVBAR_SPIRV_FILES)
install(FILES ${_cvbar_spirv} DESTINATION ${CMAKE_INSTALL_DATADIR}/cvbar/shaders
        COMPONENT render)

# The daemon's service: unit, user, config (example kept beside the docs).
set(_cvbar_units ${CMAKE_BINARY_DIR}/systemd)
configure_file(${CMAKE_SOURCE_DIR}/server/trackd/systemd/cvbar-trackd.service.in
               ${_cvbar_units}/cvbar-trackd.service @ONLY)
configure_file(${CMAKE_SOURCE_DIR}/client/render/systemd/cvbar-render@.service.in
               ${_cvbar_units}/cvbar-render@.service @ONLY)
install(FILES ${_cvbar_units}/cvbar-trackd.service DESTINATION ${CVBAR_SYSTEMD_SYSTEM_DIR}
        COMPONENT trackd)
install(FILES ${CMAKE_SOURCE_DIR}/server/trackd/systemd/cvbar-trackd.sysusers.conf
        DESTINATION ${CVBAR_SYSUSERS_DIR} RENAME cvbar-trackd.conf COMPONENT trackd)
install(FILES ${CMAKE_SOURCE_DIR}/server/trackd/trackd.yaml DESTINATION ${CVBAR_CONFIG_DIR}
        COMPONENT trackd)
install(FILES ${CMAKE_SOURCE_DIR}/server/trackd/trackd.yaml
        DESTINATION ${CVBAR_DOC_DIR}/server/trackd/examples COMPONENT trackd)
install(FILES ${_cvbar_units}/cvbar-render@.service DESTINATION ${CVBAR_SYSTEMD_USER_DIR}
        COMPONENT render)

# The Python client and the protobuf module the build generates for it.
install(DIRECTORY ${CMAKE_SOURCE_DIR}/client/python/cvbar DESTINATION ${CVBAR_INSTALL_PYTHONDIR}
        COMPONENT python PATTERN __pycache__ EXCLUDE)
install(FILES ${CMAKE_BINARY_DIR}/python/cvbar_proto/__init__.py
              ${CMAKE_BINARY_DIR}/python/cvbar_proto/cvbar_pb2.py
        DESTINATION ${CVBAR_INSTALL_PYTHONDIR}/cvbar_proto COMPONENT python)
install(DIRECTORY ${CMAKE_SOURCE_DIR}/client/python/examples
        DESTINATION ${CVBAR_DOC_DIR}/client/python COMPONENT python PATTERN __pycache__ EXCLUDE)

# Docs, in the source tree's layout, each with its folder's package.
# (Not tests/: their notes are for developers.)
file(GLOB_RECURSE _cvbar_docs RELATIVE ${CMAKE_SOURCE_DIR} CONFIGURE_DEPENDS
     ${CMAKE_SOURCE_DIR}/server/*.md ${CMAKE_SOURCE_DIR}/client/*.md
     ${CMAKE_SOURCE_DIR}/proto/*.md ${CMAKE_SOURCE_DIR}/shaders/*.md
     ${CMAKE_SOURCE_DIR}/calib/*.md ${CMAKE_SOURCE_DIR}/scripts/*.md)
foreach(doc README.md ${_cvbar_docs})
  get_filename_component(dir ${doc} DIRECTORY)
  if(doc MATCHES "^server/")
    set(component trackd)
  elseif(doc MATCHES "^(client/(render|brick|gpu|volume|view)|shaders)/")
    set(component render)
  elseif(doc MATCHES "^client/python/")
    set(component python)
  else()
    set(component tools)
  endif()
  install(FILES ${CMAKE_SOURCE_DIR}/${doc} DESTINATION ${CVBAR_DOC_DIR}/${dir}
          COMPONENT ${component})
endforeach()

# --- CPack: the Debian packages ------------------------------------------
set(CPACK_GENERATOR DEB)
set(CPACK_PACKAGE_NAME cvbar)
set(CPACK_PACKAGE_VERSION ${PROJECT_VERSION})
set(CPACK_PACKAGE_CONTACT "cvbar maintainers <cvbar@localhost>")
set(CPACK_PACKAGE_DESCRIPTION_SUMMARY "head-tracked stereo volume visualisation")
set(CPACK_PACKAGE_DIRECTORY ${CMAKE_BINARY_DIR}/packages)
set(CPACK_PACKAGING_INSTALL_PREFIX ${CMAKE_INSTALL_PREFIX})
set(CPACK_STRIP_FILES ON)
set(CPACK_COMPONENTS_ALL trackd render tools python)
set(CPACK_DEB_COMPONENT_INSTALL ON)
set(CPACK_DEBIAN_FILE_NAME DEB-DEFAULT)
set(CPACK_DEBIAN_PACKAGE_SECTION science)
set(CPACK_DEBIAN_PACKAGE_SHLIBDEPS ON)  # Depends from the binaries' libraries (dpkg-shlibdeps)

set(CPACK_DEBIAN_TRACKD_PACKAGE_NAME cvbar-trackd)
set(CPACK_COMPONENT_TRACKD_DESCRIPTION
    "cvbar tracking daemon\n The head-tracking daemon (cameras to poses, pose service cvbar.v1)\n with its systemd unit cvbar-trackd.service and /etc/cvbar/trackd.yaml.")
set(CPACK_DEBIAN_TRACKD_PACKAGE_RECOMMENDS systemd)
set(CPACK_DEBIAN_RENDER_PACKAGE_NAME cvbar-render)
set(CPACK_COMPONENT_RENDER_DESCRIPTION
    "cvbar stereo volume renderer\n Headless Vulkan stereo volume renderer and brick preprocessor, their\n SPIR-V shaders and the per-display user unit cvbar-render@.service.")
set(CPACK_DEBIAN_RENDER_PACKAGE_RECOMMENDS "mesa-vulkan-drivers | vulkan-icd")
set(CPACK_DEBIAN_RENDER_PACKAGE_SUGGESTS mricron-data)  # the default --volume
set(CPACK_DEBIAN_TOOLS_PACKAGE_NAME cvbar-tools)
set(CPACK_COMPONENT_TOOLS_DESCRIPTION
    "cvbar command-line tools\n cvbar-pose (pose service client) and cvbar-calib (camera, rig and\n canvas calibration), with the cvbar documentation.")
set(CPACK_DEBIAN_PYTHON_PACKAGE_NAME python3-cvbar)
set(CPACK_COMPONENT_PYTHON_DESCRIPTION
    "cvbar Python client\n A blocking Python client of cvbar-trackd's pose service.")
set(CPACK_DEBIAN_PYTHON_PACKAGE_ARCHITECTURE all)
set(CPACK_DEBIAN_PYTHON_PACKAGE_DEPENDS "python3, python3-protobuf")
set(CPACK_DEBIAN_PYTHON_PACKAGE_SECTION python)

# cvbar-trackd's maintainer scripts: the user from sysusers.d, the config
# as a conffile (dpkg keeps the admin's edits).
set(_cvbar_deb ${CMAKE_BINARY_DIR}/debian/trackd)
file(CONFIGURE OUTPUT ${_cvbar_deb}/conffiles CONTENT "${CVBAR_CONFIG_DIR}/trackd.yaml\n")
foreach(script postinst prerm postrm)
  configure_file(${CMAKE_SOURCE_DIR}/server/trackd/systemd/${script}.in ${_cvbar_deb}/${script}
                 @ONLY FILE_PERMISSIONS OWNER_READ OWNER_WRITE OWNER_EXECUTE GROUP_READ
                 GROUP_EXECUTE WORLD_READ WORLD_EXECUTE)
endforeach()
set(CPACK_DEBIAN_TRACKD_PACKAGE_CONTROL_EXTRA
    ${_cvbar_deb}/conffiles ${_cvbar_deb}/postinst ${_cvbar_deb}/prerm ${_cvbar_deb}/postrm)
set(CPACK_DEBIAN_TRACKD_PACKAGE_CONTROL_STRICT_PERMISSION ON)

include(CPack)
