# Installs the web app beside the executable (${PROJECT_BINARY_DIR}/web), where `portrait3d
# serve` finds it: the page's own files as they are, and the vendor files of vendor.tsv from
# web/node_modules (deploy/install_web.sh runs `npm ci` from package-lock.json), each checked
# against its sha256 and named with its pinned version.
set(p3d_web_sources index.html style.css favicon.svg app.js api.js messages.js)
set(p3d_web_out ${PROJECT_BINARY_DIR}/web)
set(p3d_web_outputs "")
foreach(name ${p3d_web_sources})
  add_custom_command(OUTPUT ${p3d_web_out}/${name}
    COMMAND ${CMAKE_COMMAND} -E copy ${CMAKE_CURRENT_SOURCE_DIR}/${name} ${p3d_web_out}/${name}
    DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${name}
    COMMENT "web app: ${name}")
  list(APPEND p3d_web_outputs ${p3d_web_out}/${name})
endforeach()

file(STRINGS ${CMAKE_CURRENT_SOURCE_DIR}/vendor.tsv p3d_vendor_rows REGEX "^[^#]")
foreach(row ${p3d_vendor_rows})
  string(REPLACE "\t" ";" fields "${row}")
  list(GET fields 0 name)
  list(GET fields 1 member)
  list(GET fields 2 sha256)
  add_custom_command(OUTPUT ${p3d_web_out}/vendor/${name}
    COMMAND ${CMAKE_COMMAND} -DSOURCE=${CMAKE_CURRENT_SOURCE_DIR}/node_modules/${member}
            -DDEST=${p3d_web_out}/vendor/${name} -DSHA256=${sha256}
            -P ${CMAKE_CURRENT_SOURCE_DIR}/install_vendor.cmake
    DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/vendor.tsv ${CMAKE_CURRENT_SOURCE_DIR}/package-lock.json
    COMMENT "web app: vendor/${name}")
  list(APPEND p3d_web_outputs ${p3d_web_out}/vendor/${name})
endforeach()
add_custom_target(web_app ALL DEPENDS ${p3d_web_outputs})
