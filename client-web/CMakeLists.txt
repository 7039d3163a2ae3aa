# The browser viewer's files (index.html, *.js, *.css directly in this folder), embedded
# into the server binary at build time: vlic-server serves them from a fresh clone with
# nothing installed beside it, and a page can never be out of step with its server.
file(GLOB web_files CONFIGURE_DEPENDS
     ${CMAKE_CURRENT_SOURCE_DIR}/*.html ${CMAKE_CURRENT_SOURCE_DIR}/*.js ${CMAKE_CURRENT_SOURCE_DIR}/*.css)
list(SORT web_files)
if(NOT web_files MATCHES "index\\.html")
  message(FATAL_ERROR "client-web/index.html is missing")
endif()
set(generated ${CMAKE_CURRENT_BINARY_DIR}/web_assets.cpp)
vlic_embed(${generated} ${PROJECT_SOURCE_DIR}/cmake/EmbedAssets.cmake
           "Embedding the web viewer (${CMAKE_CURRENT_SOURCE_DIR})" ${web_files})

vlic_module(client_web src/assets.cpp ${generated})
