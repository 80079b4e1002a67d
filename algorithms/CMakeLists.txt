# kerb_algorithms: PPO, CPO and Parallel CPO behind one algorithm interface (issues 3, 4).
# No sources yet; the target fixes the dependency direction agents <- algorithms.
add_library(kerb_algorithms INTERFACE)
add_library(kerb::algorithms ALIAS kerb_algorithms)
target_link_libraries(kerb_algorithms INTERFACE kerb_agents)
