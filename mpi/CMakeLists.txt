# kerb_mpi: the processes of one kerb command under an MPI launcher (mpirun, mpiexec, srun), Open MPI
# from Debian. Only the CLI links it: the libraries below it and the Python module never load MPI.
# The C API from C++ (MPI's C++ bindings are deprecated and left out).
set(MPI_CXX_SKIP_MPICXX ON)
find_package(MPI REQUIRED COMPONENTS CXX)
add_library(kerb_mpi STATIC src/world.cpp)
target_include_directories(kerb_mpi PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(kerb_mpi PUBLIC kerb_agents PRIVATE MPI::MPI_CXX fmt::fmt kerb_warnings)
