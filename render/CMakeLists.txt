# kerb_render: OSMesa off-screen rendering and videos (issue 7). Reads sim state, never changes it.
# No sources yet; the target fixes the dependency direction sim <- render.
add_library(kerb_render INTERFACE)
add_library(kerb::render ALIAS kerb_render)
target_link_libraries(kerb_render INTERFACE kerb_sim)
