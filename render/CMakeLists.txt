# kerb_render: headless OSMesa rendering of the tasks, the HUD and video files. Reads sim state,
# never changes it; nothing in sim, agents or algorithms depends on it.
find_package(PkgConfig REQUIRED)
pkg_check_modules(OSMESA REQUIRED IMPORTED_TARGET osmesa)
# H.264 files are written through FFmpeg's libraries directly (libx264 with a chosen preset); the
# other codecs through OpenCV's VideoWriter, which uses the same FFmpeg.
pkg_check_modules(FFMPEG REQUIRED IMPORTED_TARGET libavcodec libavformat libavutil libswscale)
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs videoio)
find_package(Threads REQUIRED)
file(GLOB KERB_RENDER_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(kerb_render ${KERB_RENDER_SOURCES})
add_library(kerb::render ALIAS kerb_render)
target_include_directories(kerb_render PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include> $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_include_directories(kerb_render SYSTEM PUBLIC ${OpenCV_INCLUDE_DIRS})
# Only libOSMesa provides the GL entry points: never link libGL into the same program.
target_link_libraries(kerb_render PUBLIC kerb_sim kerb_tasks ${OpenCV_LIBS} PRIVATE PkgConfig::OSMESA PkgConfig::FFMPEG fmt::fmt Threads::Threads
                                          $<BUILD_INTERFACE:kerb_warnings>)
