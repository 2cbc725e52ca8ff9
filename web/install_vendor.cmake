# cmake -DSOURCE=FILE -DDEST=FILE -DSHA256=HEX -P install_vendor.cmake: copies a file of
# web/node_modules into the installed web app once its checksum is the pinned one.
if(NOT EXISTS "${SOURCE}")
  message(FATAL_ERROR "${SOURCE} is missing: run deploy/install_web.sh (npm ci in web/)")
endif()
file(SHA256 "${SOURCE}" actual)
if(NOT actual STREQUAL SHA256)
  message(FATAL_ERROR "${SOURCE}: sha256 ${actual}, expected ${SHA256} (web/vendor.tsv)")
endif()
get_filename_component(dir "${DEST}" DIRECTORY)
file(MAKE_DIRECTORY "${dir}")
file(COPY_FILE "${SOURCE}" "${DEST}")
