# kerb_agents: the Actor-Critic-Risk networks and the synchronized parallel car-learners (issue 3).
# No sources yet; the target fixes the dependency direction sim <- agents.
add_library(kerb_agents INTERFACE)
add_library(kerb::agents ALIAS kerb_agents)
target_link_libraries(kerb_agents INTERFACE kerb_sim)
